"""The TOML helpers that diagram files and sweep specs share: the line of a key, the
keyword arguments of a factory."""

from __future__ import annotations

from nnpid_cosim.files.tomlfile import TomlLocator, keyword_parameters

TEXT = """\
name = "x"
[grid]
payload = [1.0]
nnpid-ac.q = [1e-6]
[grid.pid]
kp = [1.0]
[blocks.arm]
type = "ArmPlantBlock"
payload = 2.0
"""


def test_the_locator_finds_dotted_keys_sub_tables_and_block_keys():
    loc = TomlLocator(TEXT, "spec.toml")
    assert loc.line((), ("name",)) == 1
    assert loc.line(("grid",), ("payload",)) == 3
    assert loc.line(("grid",), ("nnpid-ac", "q")) == 4  # a dotted key
    assert loc.line(("grid",), ("pid", "kp")) == 6  # a sub-table [grid.pid]
    assert loc.line(("grid",), ("missing",)) == 2  # falls back to the table's header
    assert loc.block_line("arm") == 7 and loc.block_line("arm", "payload") == 9
    assert loc.line_of(r"^type\s*=") == 8
    assert loc.where(4) == "spec.toml:4" and loc.where(None) == "spec.toml"


class _Base:
    def __init__(self, a, b=1, **kwargs):
        pass


class _Root(_Base):
    def __init__(self, c, *, d=2, **kwargs):
        super().__init__(**kwargs)


class _Top(_Root):
    def __init__(self, e=0, **kwargs):
        super().__init__(**kwargs)


class _Closed:
    def __init__(self, x, y=0):
        pass


class _Leaf(_Closed):
    def __init__(self, z=1, **kwargs):
        super().__init__(**kwargs)


def test_keyword_parameters_of_a_factory_and_up_the_mro():
    assert keyword_parameters(_Top) == (["e"], [], True)
    assert keyword_parameters(_Leaf, follow_kwargs=True) == (["z", "x", "y"], ["x"], False)
    names, required, var_kw = keyword_parameters(_Top, follow_kwargs=True)
    assert names == ["e", "c", "d", "a", "b"] and required == ["c", "a"] and var_kw

    def f(p, q=1, *args, **kw):
        pass

    assert keyword_parameters(f) == (["p", "q"], ["p"], True)
