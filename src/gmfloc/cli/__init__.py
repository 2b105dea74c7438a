"""The ``gmfloc`` command line: :mod:`.main` (the entry point and the parser),
:mod:`.tricyclist` (``gmfloc tricyclist``), :mod:`.radio` (``gmfloc radio …`` and
``gmfloc demo``), :mod:`.bench` (``gmfloc bench``), all built on :mod:`.common` (the
shared parser, errors, output directory, ``--option`` and ``--resume`` helpers)."""
