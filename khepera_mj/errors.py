"""Exception types the command line turns into one line: bad input (exit 2), failed runs (exit 1).

``khepera-mj`` exit codes: 0 success; 1 the run started and failed (:class:`RunFailure`: physics
unstable, the robot left the arena, the video encoder died, the disk is full; every output that
could be written was); 2 bad input (:class:`UserInputError`: an argument, a file, a value, an
output that cannot be written, a rendering back-end that is not available), reported before any
simulation; 130 interrupted (Ctrl-C); 141 standard output closed; 143 terminated (SIGTERM).
"""


class UserInputError(ValueError):
    """Base of every error caused by what the user wrote (a file, a flag, a parameter).

    The message is one line naming the file or flag, the key and the expected value.
    """


class OutputPathError(UserInputError):
    """An output file cannot be written there (a directory, a read-only place, no such folder)."""


class RunFailure(RuntimeError):
    """A run that started could not finish as asked: physics, the encoder, the disk.

    The message is one line naming what failed (and the file, for an output).
    """


class EncoderError(RunFailure):
    """The video encoder (ffmpeg) stopped or reported an error; the partial video is deleted."""


class Terminated(KeyboardInterrupt):
    """SIGTERM, turned into an exception so that every ``finally`` (partial files) runs.

    A subclass of :class:`KeyboardInterrupt`, so that code stopping cleanly on Ctrl-C (a sweep)
    stops the same way on SIGTERM.
    """
