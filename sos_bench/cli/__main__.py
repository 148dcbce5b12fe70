"""`python -m sos_bench.cli`: the `sos-bench` command."""

from . import main

main()
