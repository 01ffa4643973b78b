"""Exception types for bad input: the command line reports them in one line with exit status 2."""


class UserInputError(ValueError):
    """Base of every error caused by what the user wrote (a file, a flag, a parameter).

    The message is one line naming the file or flag, the key and the expected value.
    """
