"""The reproduction of the paper's case study (``trustuav reproduce``).

- :mod:`.reproduce`: the steps, their cache and the files written to ``out/``;
- :mod:`.text`: every sentence of the report, computed from the results;
- :mod:`.report`: report.md and report.html.
"""
