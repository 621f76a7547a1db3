"""Control design for dynalab models (issue 13)."""
