"""Reports: Table I with confidence intervals."""
