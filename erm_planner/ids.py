"""Request ids where they are shown (log lines, published fields) and stored (file names).

A request id is the key of a request (duplicates, cancels, matching an answer), so
the broker keeps it in full; everywhere it is only *shown* it goes through
:func:`shown_id`, so that no id's size reaches a log line (or ``/rosout``, which
republishes every log line) unbounded. Recordings are named with :func:`file_stem`:
the id's file-name-safe characters, cut, plus a short hash of the full id, so that
two ids that differ only in characters outside the file-name alphabet (``p2/collide``,
``p2?collide``) never map to the same file, and a 1 MB id gives a short name.
"""

from __future__ import annotations

import hashlib
import re

LOG_ID_CHARS = 80          # an id in a log line or a published message is at most this long
FILE_STEM_CHARS = 80       # the readable part of a recording's file name
HASH_CHARS = 10            # hex digits of the full id's SHA-1 in a file name


def id_hash(request_id: str, n: int = HASH_CHARS) -> str:
    return hashlib.sha1(request_id.encode("utf-8", "surrogatepass")).hexdigest()[:n]


def shown_id(request_id: str, limit: int = LOG_ID_CHARS) -> str:
    """``request_id`` if it is at most ``limit`` characters, else a prefix of it and a
    note ``...[N chars, sha1 XXXXXXXX]``, in all at most ``limit`` characters (>= 40)."""
    text = str(request_id)
    if len(text) <= limit:
        return text
    note = f"...[{len(text)} chars, sha1 {id_hash(text, 8)}]"
    return text[:max(limit - len(note), 0)] + note


def file_stem(request_id: str) -> str:
    """The file name (without extension) of ``request_id``'s recording: its safe
    characters (at most FILE_STEM_CHARS), ``-`` and the first HASH_CHARS hex digits of the
    SHA-1 of the full id. Unique per id (up to a hash collision); bounded in length."""
    safe = re.sub(r"[^A-Za-z0-9_.-]+", "_", request_id).strip("._")[:FILE_STEM_CHARS]
    return f"{safe or 'plan'}-{id_hash(request_id)}"
