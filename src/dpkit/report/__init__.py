"""Reports: tables and figures comparing evaluation results."""
