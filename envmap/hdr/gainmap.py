"""Does a JPEG announce an HDR payload (a gain map) that its decode did not deliver?

An Ultra HDR / ISO 21496-1 JPEG is an SDR base image whose metadata announces a gain map
stored after it (as a second image of the file's MPF index).  When the gain map cannot
be decoded — the file was cut short, the codec lacks libultrahdr — OpenImageIO quietly
returns the 8-bit base image, so :func:`envmap.load` would return values in [0, 1] in
place of the HDR range.  :func:`announced_hdr_payload` reads the markers of the base
image (before its first scan) so the reader can tell the two apart.

References
----------
ISO/TS 21496-1:2025, *Gain map metadata for image conversion* (the
``urn:iso:std:iso:ts:21496:-1`` APP2 marker); Adobe, *Gain Map Specification* 1.0
(2022), XMP namespace ``http://ns.adobe.com/hdr-gain-map/1.0/`` (``hdrgm:``); Google,
*Ultra HDR Image Format* v1.1 (2023), which uses both.
"""

from __future__ import annotations

#: (marker, payload signature, what the file announces)
_SIGNATURES = (
    (0xE2, b"urn:iso:std:iso:ts:21496:-1", "an ISO 21496-1 gain map"),
    (0xE1, b"http://ns.adobe.com/hdr-gain-map/", "an Ultra HDR gain map (hdrgm XMP)"),
)
_SOS, _EOI = 0xDA, 0xD9
_MAX_HEADER = 1 << 20  # markers before the first scan: ICC, XMP, MPF (~64 kB each)


def announced_hdr_payload(path: str) -> str | None:
    """What HDR payload the JPEG ``path`` announces before its first scan, or ``None``.

    Parameters
    ----------
    path : str
        A JPEG file (anything else, or an unreadable file, gives ``None``).

    Returns
    -------
    str or None
        E.g. ``"an ISO 21496-1 gain map"``.
    """
    try:
        with open(path, "rb") as f:
            head = f.read(_MAX_HEADER)
    except OSError:
        return None
    if not head.startswith(b"\xff\xd8"):
        return None
    i = 2
    while i + 4 <= len(head) and head[i] == 0xFF:
        marker = head[i + 1]
        if marker in (_SOS, _EOI):
            break
        if marker == 0xFF:  # fill byte
            i += 1
            continue
        length = int.from_bytes(head[i + 2 : i + 4], "big")
        body = head[i + 4 : i + 2 + length]
        for m, sig, what in _SIGNATURES:
            if marker == m and sig in body:
                return what
        i += 2 + length
    return None


__all__ = ["announced_hdr_payload"]
