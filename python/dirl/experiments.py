"""`python -m dirl.experiments`: see `dirl.learn.experiments` (needs the `learn` extra)."""
from dirl.learn.experiments import main

if __name__ == "__main__":
    import signal as _signal

    # Ctrl-C must interrupt even when SIGINT started ignored (a background job of a shell).
    _signal.signal(_signal.SIGINT, _signal.default_int_handler)
    main()
