"""Local destinations: the one check of a folder or file the caller is about to write, and of a file name read from
an untrusted manifest, both done before anything is read or written.

A manifest (an artifact's, or a pulled release's) is input from whoever wrote the store: its file names become local
paths only through `inside`, which refuses any that could land outside the destination folder.
"""

import os
from pathlib import Path

from storage.errors import InvalidKeyError, StorageError
from storage.keys import validate_key


def inside(root: str | os.PathLike[str], name: str) -> Path:
    """The path of the file `name` ("/"-separated) under the folder `root`, refused with `InvalidKeyError` when the
    name is absolute, has a ".." or empty component, a NUL, another control character or a backslash, or resolves
    outside `root` (a symbolic link on the way)."""
    base = Path(root)
    try:
        path = base.joinpath(*validate_key(name).split("/"))
    except InvalidKeyError as exc:
        raise InvalidKeyError(str(exc).replace("object key", "file name", 1)) from None
    if not path.resolve().is_relative_to(base.resolve()):
        raise InvalidKeyError(f"file name {name!r} resolves outside {base} (through a symbolic link)")
    return path


def check_writable(path: str | os.PathLike[str], *, folder: bool, what: str) -> Path:
    """`path` if it can be written as a folder (`folder`) or a file, else `StorageError` naming why: it exists as the
    other kind, or its nearest existing ancestor is not a folder this process may write into. Creates nothing."""
    target = Path(path)
    if target.exists() and target.is_dir() != folder:
        raise StorageError(f"cannot write {what} {target}: it is a {'file' if folder else 'folder'}, not a "
                           f"{'folder' if folder else 'file'}")
    ancestor = target.absolute() if folder else target.absolute().parent
    while not ancestor.exists() and not ancestor.is_symlink():
        ancestor = ancestor.parent
    if not ancestor.is_dir():
        raise StorageError(f"cannot write {what} {target}: {ancestor} is not a folder")
    if not os.access(ancestor, os.W_OK | os.X_OK):
        raise StorageError(f"cannot write {what} {target}: {ancestor} is not writable")
    return target
