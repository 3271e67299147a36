"""
The `randvib` command line.

`main` holds the entry point and the analysis commands; `model`, `ros` and `bag` the command
groups; `common` and `progress` what they share.

Nothing else in the package imports this one. The `ros` and `bag` runners that need rclpy or
mcap are imported only when they run (`common.run_later`), so that the analysis commands and
every `--help` page load neither.
"""
