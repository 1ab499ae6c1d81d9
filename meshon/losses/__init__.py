"""Objective terms of the paper: proximity loss and IPC barrier."""
