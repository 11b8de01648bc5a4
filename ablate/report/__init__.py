"""Reporting on sweeps and studies: the table, the claims, the page, the results bundle, the `ablate-report` CLI."""
