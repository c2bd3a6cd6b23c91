"""Run results: the record of a run, report.json and the summary table, the run folder, the
figures."""
