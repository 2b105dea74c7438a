"""The ``gmfloc`` command line: :mod:`.main` (entry point and the tricyclist study),
:mod:`.radio` (``gmfloc radio …`` and ``gmfloc demo``), :mod:`.bench` (``gmfloc bench``)."""
