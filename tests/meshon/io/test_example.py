"""The example format: valid examples load, bad input is reported with the file and the problem."""

import pytest

from meshon.core.errors import InputError
from meshon.io.example import load_example, read_example_spec
from tests.conftest import EXAMPLES


def _yaml(folder, extra: str, base="{mesh: base.obj}", accessory="{mesh: acc.obj}"):
    (folder / "example.yaml").write_text(f"base: {base}\naccessory: {accessory}\nregion: region.txt\n{extra}")


def _example(tmp_path, region="0 1 2\n", base=None):
    (tmp_path / "base.obj").write_text(base or "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 2 3\nf 1 2 4\nf 1 3 4\nf 2 3 4\n")
    (tmp_path / "acc.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    (tmp_path / "region.txt").write_text(region)
    (tmp_path / "example.yaml").write_text("base: {mesh: base.obj}\naccessory: {mesh: acc.obj}\nregion: region.txt\n")
    return tmp_path


def test_valid_example_loads(tmp_path):
    example = load_example(_example(tmp_path))
    assert example.region_faces.tolist() == [0, 1, 2]
    assert example.base.faces.shape == (4, 3)


@pytest.mark.parametrize(
    ("mutate", "message"),
    [
        (lambda p: (p / "example.yaml").unlink(), "example.yaml: missing"),
        (lambda p: (p / "acc.obj").unlink(), "accessory mesh file"),
        (lambda p: (p / "region.txt").write_text(""), "region is empty"),
        (lambda p: (p / "region.txt").write_text("0 99"), "out of range"),
        (lambda p: (p / "region.txt").write_text("0 x"), "integer face indices"),
        (lambda p: (p / "base.obj").write_text("v 0 0 0\n"), "empty mesh"),
        (lambda p: (p / "base.obj").write_text("v 0 0 nan\nv 1 0 0\nv 0 1 0\nf 1 2 3\n"), "non-finite"),
        (lambda p: (p / "base.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n"), "out of range"),
        (lambda p: (p / "example.yaml").write_text("base: {mesh: base.obj}\n"), "'accessory' must be"),
        (lambda p: (p / "example.yaml").write_text("base: [unclosed\n"), "not valid YAML"),
        (lambda p: (p / "example.yaml").write_bytes(b"base: {mesh: \xff}\n"), "not UTF-8"),
        (lambda p: (p / "region.txt").write_bytes(b"0 1 \xfe\xff 2\n"), "region is not UTF-8"),
        (lambda p: (p / "region.txt").write_text("0 99999999999999999999999\n"), "region index 99999999999999999999999"),
        (lambda p: _yaml(p, "materail: felt\n"), "unknown key 'materail'; valid keys"),
        (lambda p: _yaml(p, "", accessory="{mesh: acc.obj, materail: felt}"), "unknown key accessory.'materail'; did you mean 'material'"),
        (lambda p: _yaml(p, "", base="{mesh: base.obj, txt: a head}"), "unknown key base.'txt'; did you mean 'text'"),
        (lambda p: _yaml(p, "", accessory="{mesh: acc.obj, material: {E: -5, nu: 0.3}}"), "E must be finite and positive"),
        (lambda p: _yaml(p, "", accessory="{mesh: acc.obj, material: {E: .inf, nu: 0.3}}"), "E must be finite and positive"),
        (lambda p: _yaml(p, "", accessory="{mesh: acc.obj, material: {E: 5.0e+4, nu: 0.5}}"), "nu must lie in"),
        (lambda p: _yaml(p, "", accessory="{mesh: acc.obj, material: {E: 5.0e+4}}"), "needs both E and nu"),
        (lambda p: _yaml(p, "", accessory="{mesh: acc.obj, material: {E: 5.0e+4, nu: 0.3, rho: 1}}"), "unknown key"),
    ],
)
def test_bad_input_is_reported_with_the_file(tmp_path, mutate, message):
    folder = _example(tmp_path)
    mutate(folder)
    with pytest.raises(InputError, match=message) as info:
        load_example(folder)
    assert str(tmp_path) in str(info.value)


def test_builtin_examples_are_valid():
    names = sorted(p.name for p in EXAMPLES.iterdir() if (p / "example.yaml").is_file())
    assert len(names) >= 6
    for name in names:
        spec = read_example_spec(EXAMPLES / name)
        assert spec.fingerprint() == read_example_spec(EXAMPLES / name).fingerprint()
        assert len(load_example(EXAMPLES / name).region_faces) > 0


def test_numeric_material_is_read_as_numbers(tmp_path):
    folder = _example(tmp_path)
    _yaml(folder, "", accessory="{mesh: acc.obj, material: {E: 500, nu: 0.25}}")
    assert read_example_spec(folder).material == {"E": 500.0, "nu": 0.25}  # clamped later, by Step 4's min_young
