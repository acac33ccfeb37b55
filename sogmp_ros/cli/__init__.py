"""The `sogmp <verb>` command line."""
