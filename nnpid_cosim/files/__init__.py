"""Diagrams as files: what the command line, the studio and users read and write.

- :mod:`~nnpid_cosim.files.diagram_file`: loading a diagram file (TOML) into a
  :class:`~nnpid_cosim.diagram.Diagram` (:func:`~nnpid_cosim.files.diagram_file.load_diagram`);
- :mod:`~nnpid_cosim.files.diagram_toml`: saving one (``Diagram.to_toml``);
- :mod:`~nnpid_cosim.files.block_registry`: the block types a diagram file may name;
- :mod:`~nnpid_cosim.files.tomlfile`: what diagram files and sweep specs share (line
  numbers of keys, keyword introspection).

Nothing is imported here; import the module you need.
"""

__all__: list[str] = []
