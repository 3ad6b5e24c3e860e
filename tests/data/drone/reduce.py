"""How brighton_beach/ was made: each original image shrunk to WIDTH pixels wide, its EXIF tags (GPS
included) kept.

    python tests/data/drone/reduce.py ORIGINALS_FOLDER tests/data/drone/brighton_beach

Pillow, not OpenCV: OpenCV's writer drops the EXIF block, and with it the GPS that ``nerfgym poses`` reads.
"""

import sys
from pathlib import Path

from PIL import Image

WIDTH, QUALITY = 800, 85


def main(src: str, dst: str) -> None:
    out = Path(dst)
    out.mkdir(parents=True, exist_ok=True)
    for path in sorted(Path(src).glob("*.JPG")):
        with Image.open(path) as im:
            small = im.resize((WIDTH, round(im.height * WIDTH / im.width)), Image.Resampling.LANCZOS)
            exif = im.getexif()  # the tags, without the 50 kB thumbnail the camera embeds
            for ifd in (0x8769, 0x8825):  # Exif (focal length), GPS: loaded so that they are written back
                exif.get_ifd(ifd)
            small.save(out / path.name, quality=QUALITY, exif=exif.tobytes())
        print(out / path.name)


if __name__ == "__main__":
    main(*sys.argv[1:3])
