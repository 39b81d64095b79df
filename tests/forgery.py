"""What an attacker with a text editor does to a certificate file: edit it and re-sign it
(the sha256 is a checksum, not a signature)."""

import json

from contactsos.certificate import digest


def forged(path, data, name="forged.json"):
    """`data` written beside `path` and re-signed: the checksum is no defence."""
    data = dict(data)
    data["sha256"] = digest(data)
    out = path.parent / name
    out.write_text(json.dumps(data))
    return out
