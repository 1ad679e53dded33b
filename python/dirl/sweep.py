"""`python -m dirl.sweep FILE.toml`: see `dirl.learn.sweep` (needs the `learn` and `ray` extras)."""
from dirl.learn.sweep import main

if __name__ == "__main__":
    import signal as _signal

    # Ctrl-C must interrupt even when SIGINT started ignored (a background job of a shell).
    _signal.signal(_signal.SIGINT, _signal.default_int_handler)
    main()
