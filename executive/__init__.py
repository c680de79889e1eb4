"""station-align's behaviour-tree executive: task and tree files in, a job ticked on a clock, a journal out.

Rooms, and the one direction imports flow between them (a room imports only rooms above it in
this list; checked by tests/test_architecture.py, which walks every import with ``ast``):

    trees/     task and tree files, node kinds (built-ins, the leaf base class, the registry), building
               a checked tree from a task, showing it, ticking it on a clock
    leaves/    the job's leaves (search, station, teach, calibrate): thin, over the skills
    faults/    fault plans and injection, from Python or a faults/1 file
    journal/   the journal file, recording a run into it, replaying it, comparing values
    run/       the job: backends (simulated cell or real), checks before a run, the run and resume,
               the console, the replay of a job's journal
    view/      looking at a run: the HTML run report and the MCAP export, from a journal
    campaign/  many runs on Dask, the randomized fault campaign, invariants read from journals
    testing/   the test API: a tick-by-tick harness, fakes and toy leaves

``executive/cli.py`` (``run-tree``) is the front door: it may import every room, and no room imports it.

The executive imports ``skills`` (never cv2 or rtde); ``skills`` never imports the executive.
"""

