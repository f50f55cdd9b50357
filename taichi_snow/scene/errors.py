"""The one error a scene can raise: ``SceneError``, printed as ``PATH:LINE: key: reason``."""


class SceneError(Exception):
    """A scene that cannot be used: ``str(err) == "PATH:LINE: key: reason"``."""

    def __init__(self, path, line, key, reason):
        self.path, self.line, self.key, self.reason = str(path), line, key, reason
        super().__init__(str(self))

    def __str__(self):
        where = self.path if self.line is None else f"{self.path}:{self.line}"
        return " ".join(f"{where}: {self.key}: {self.reason}".splitlines())

    def __reduce__(self):
        return (SceneError, (self.path, self.line, self.key, self.reason))
