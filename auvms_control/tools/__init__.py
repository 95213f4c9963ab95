"""The command-line tools (``auvms ...``: cli, demo, evaluate, report, replay-controller, bench, benchmark,
the general loop), the launcher (``launch``) and the DDS environment of every process (``rosenv``)."""
