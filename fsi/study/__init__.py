"""Studies: cached cases run in dependency order, and the report they make.

``pipeline``: the case cache, the runner and its progress line; ``paper``: the paper's study
as cases; ``report``: report.md / report.html from the case records.
"""
