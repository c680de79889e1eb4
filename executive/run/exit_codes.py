"""The exit codes of ``run-tree``, in one place (the command line, the job and the campaigns' checks)."""

EXIT_OK = 0               # every station aligned (or the job of another kind succeeded)
EXIT_STATION_FAILED = 1   # a station failed cleanly
EXIT_BAD_INPUT = 2        # a file, option or parameter is wrong; nothing moved
EXIT_FAULT = 3            # a robot or camera fault; no further motion until the operator resets
EXIT_INTERRUPTED = 130    # Ctrl-C: the shells' 128 + SIGINT; the arm was stopped
