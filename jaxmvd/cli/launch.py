"""Starting a command and ending it: parse the flags (and check them: `parse_command`, before
JAX is imported), start JAX and the compilation cache (`start_command`), join the processes
of a multi-process launch (only process 0 speaks and writes), the output folder written whole
or not at all, and the exit statuses."""
from __future__ import annotations

import os
import sys

from jaxmvd import backend, distributed
from jaxmvd.cli.configs import resolve_preset
from jaxmvd.cli.flags import EXIT_ERROR, EXIT_INTERRUPTED, EXIT_USAGE, UsageError, one_line


def usage_exit(prog: str, err: UsageError) -> int:
    print(f"{prog}: error: {one_line(err)} (see --help)", file=sys.stderr)
    return EXIT_USAGE


def interrupted_exit(prog: str, err: KeyboardInterrupt) -> int:
    where = f" ({err})" if str(err) else ""
    print(f"{prog}: interrupted{where}; no output folder written", file=sys.stderr, flush=True)
    return EXIT_INTERRUPTED


def distributed_exit(prog: str, err: Exception) -> int:
    print(f"{prog}: error: {one_line(err)}", file=sys.stderr, flush=True)
    return EXIT_ERROR


def use_compile_cache(args) -> None:
    """JAX's persistent compilation cache in the per-user folder, unless --no-compile-cache or
    JAXMVD_NO_COMPILE_CACHE: a second invocation loads the executables the first compiled. A
    cache folder that cannot be created only costs the compile time."""
    if getattr(args, "no_compile_cache", False) or backend.compile_cache_disabled_by_env():
        return
    try:
        backend.enable_compilation_cache()
    except OSError as err:
        print(f"warning: no compilation cache ({one_line(err)})", file=sys.stderr)


def parse_command(build, argv):
    """What every command does first, before JAX is imported: parse argv with the parser
    `build()` makes (a bad flag: one line on stderr, SystemExit(2)) and resolve --preset. The
    command then runs `check_args` (and its own checks of the flags) before `start_library`.
    Returns (args, prog)."""
    parser = build()
    args = parser.parse_args(argv)
    if hasattr(args, "preset"):
        resolve_preset(args)
    return args, parser.prog


def start_library(args) -> None:
    """Once the flags are checked: import JAX (one CPU device per core where the user chose no
    count: `jaxmvd.backend`), quiet the NaN statistics warnings and turn on the persistent
    compilation cache (unless --no-compile-cache)."""
    backend.start_jax()
    from jaxmvd.cli.progress import quiet_nan_statistics

    quiet_nan_statistics()
    use_compile_cache(args)


def answer_usage_first(build, check) -> None:
    """What `python -m jaxmvd.X` runs before its module imports the library (JAX): parse
    sys.argv with `build()` and run `check(args)`, the command's checks of the flags alone, so
    that a usage error is one line on stderr and exit status 2 at once. Nothing else: main
    parses the same flags again."""
    args, prog = parse_command(build, None)
    try:
        check(args)
    except UsageError as err:
        sys.exit(usage_exit(prog, err))


def start_command(build, argv):
    """`parse_command` then `start_library`, for a command that checks its flags after JAX is
    imported. Returns (args, prog)."""
    args, prog = parse_command(build, argv)
    start_library(args)
    return args, prog


def shown_command(prog: str, argv=None) -> list:
    """The command as it was typed, less --out DIR (no path of this machine in a generated
    document)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    shown, skip = [], False
    for a in argv:
        if skip or a.startswith("--out="):
            skip = False
            continue
        if a == "--out":
            skip = True
            continue
        shown.append(a)
    return prog.split() + shown


# ----------------------------------------------------------------------------------------------
# Several processes: join, and let only process 0 speak
# ----------------------------------------------------------------------------------------------
def join_processes(args, prog: str) -> bool:
    """With --distributed or --coordinator: join the multi-process runtime (bounded by
    --distributed-timeout; one line naming the address and exit status 1 past it) and keep the
    stdout of process 0 for our own lines. Returns whether this process writes and prints.
    Raises DistributedError (one line) when JAX refuses to start."""
    if not (getattr(args, "distributed", False) or getattr(args, "coordinator", None)):
        return True
    distributed.initialize(args.coordinator, args.num_processes, args.process_id,
                           timeout=args.distributed_timeout)
    main = distributed.is_main_process()
    _own_stdout(main)
    return main


def _own_stdout(main: bool) -> None:
    """Gloo, the CPU collectives, writes '[Gloo] Rank 0 is connected to 1 peer ranks...' straight
    to file descriptor 1. Process 0: descriptor 1 now goes to stderr, and Python's sys.stdout to
    the real stdout, which thus holds only our table. Other processes: descriptor 1 goes to
    /dev/null (they print nothing but errors, on stderr)."""
    sys.stdout.flush()
    if main:
        real = os.dup(1)
        os.dup2(2, 1)
        sys.stdout = os.fdopen(real, "w", encoding=sys.stdout.encoding,
                               errors=sys.stdout.errors, buffering=1)
    else:
        null = os.open(os.devnull, os.O_WRONLY)
        os.dup2(null, 1)
        os.close(null)


def leave_processes() -> None:
    """The end of a multi-process command: a barrier with the other processes, so that process 0
    (which hosts the coordinator) is not gone while another still needs it."""
    distributed.shutdown()


def run_command(args, prog: str, out, work, write):
    """What every command does once its arguments are checked: join the processes (with
    --distributed or --coordinator), run `work()` with Ctrl-C and SIGTERM as a clean stop, and
    in process 0 write its result into `out`, whole or not at all, with `write(folder, result)`.

    Returns (exit status, result, main): status is None when all went well (the caller then
    prints, in the main process only), else the code to exit with, after one line on stderr."""
    try:
        main = join_processes(args, prog)
    except distributed.DistributedError as err:
        return distributed_exit(prog, err), None, False
    from jaxmvd.cli.progress import terminate_as_interrupt
    from jaxmvd.output import atomic_folder

    try:
        with terminate_as_interrupt():
            result = work()
            if main:
                with atomic_folder(out) as tmp:
                    write(tmp, result)
    except KeyboardInterrupt as err:
        return interrupted_exit(prog, err), None, main
    finally:
        leave_processes()
    return None, result, main


def report(status, main: bool, table, out) -> int:
    """A command's end after `run_command`: its status where that is not None, else 0, after
    printing (in the main process only) the lines of `table()` and the folder's name."""
    if status is not None:
        return status
    if main:
        for line in table():
            print(line)
        print(f"results: {out}")
    return 0
