"""How brighton_beach/ and caliterra/ were made: each original image shrunk to WIDTH pixels wide, its EXIF tags
(GPS included) kept, those giving the image's size in pixels (the focal plane's resolution, from which structure from
motion takes its focal length prior) made the new size's.

    python tests/data/drone/reduce.py ORIGINALS_FOLDER tests/data/drone/brighton_beach

Pillow, not OpenCV: OpenCV's writer drops the EXIF block, and with it the GPS that ``nerfgym poses`` reads.
"""

import sys
from pathlib import Path

from PIL import Image

from nerfgym.ingest.gps import EXIF_IFD, GPS_IFD, PIXEL_X, PIXEL_Y, PLANE_X, PLANE_Y

WIDTH, QUALITY = 800, 85


def main(src: str, dst: str) -> None:
    out = Path(dst)
    out.mkdir(parents=True, exist_ok=True)
    for path in sorted(p for p in Path(src).iterdir() if p.suffix.lower() in (".jpg", ".jpeg")):
        with Image.open(path) as im:
            small = im.resize((WIDTH, round(im.height * WIDTH / im.width)), Image.Resampling.LANCZOS)
            exif = im.getexif()  # the tags, without the 50 kB thumbnail the camera embeds
            tags = exif.get_ifd(EXIF_IFD)  # loaded so that it is written back (the focal length), as GPS's
            exif.get_ifd(GPS_IFD)
            factor = WIDTH / im.width
            tags.update({k: tags[k] * factor for k in (PLANE_X, PLANE_Y) if k in tags})
            tags.update({PIXEL_X: small.width, PIXEL_Y: small.height} if PIXEL_X in tags else {})
            small.save(out / path.name, quality=QUALITY, exif=exif.tobytes())
        print(out / path.name)


if __name__ == "__main__":
    main(*sys.argv[1:3])
