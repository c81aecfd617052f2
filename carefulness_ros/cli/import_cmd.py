"""`carefulness import-video|import-yarp|import-images|import-dataset`: recordings on disk into rosbag2 bags."""

from __future__ import annotations

import argparse
import re
from pathlib import Path
from typing import Any

from carefulness_ros.cli.args import add_list_option, existing_path, positive_float, positive_int

FRAMES_NATIVE = ("frames as stored: JPEG and PNG files go into CompressedImage messages unchanged, PPM, PGM "
                 "and BMP files into raw Image messages (rgb8, mono8 or mono16) at their native size")


def add_parsers(sub: Any) -> None:
    _video_parser(sub)
    _yarp_parser(sub)
    _images_parser(sub)
    _dataset_parser(sub)


def _size(text: str) -> tuple[int, int]:
    match = re.fullmatch(r"(\d+)[xX](\d+)", text.strip())
    if not match or not all(16 <= int(v) <= 8192 for v in match.groups()):
        raise argparse.ArgumentTypeError(f"{text!r} is not WIDTHxHEIGHT with sides of 16 to 8192 pixels (e.g. 320x240)")
    return int(match.group(1)), int(match.group(2))


def _topic_dir(text: str) -> tuple[str, Path]:
    name, sep, folder = text.partition("=")
    if not sep or not name.strip() or not folder.strip():
        raise argparse.ArgumentTypeError(f"{text!r} is not NAME=DIR (for example right/image_raw=dumps/right)")
    return name.strip(), Path(folder.strip())


def _storage_options(p: argparse.ArgumentParser, frames: bool = True) -> None:
    p.add_argument("--storage", choices=("mcap", "sqlite3"), default="mcap",
                   help="rosbag2 storage format (default: %(default)s)")
    if frames:
        group = p.add_mutually_exclusive_group()
        group.add_argument("--compressed", dest="encoding", action="store_const", const="compressed",
                           default="native", help="every frame as a CompressedImage on <topic>/compressed (JPEG and "
                           "PNG files as they are, the others encoded as JPEG); default: " + FRAMES_NATIVE)
        group.add_argument("--raw", dest="encoding", action="store_const", const="raw",
                           help="every frame decoded into a raw Image (rgb8, mono8 or mono16); default: "
                           "frames as stored")
    else:
        p.add_argument("--compressed", action="store_true",
                       help="JPEG CompressedImage instead of raw Image frames (default: raw rgb8)")
    p.add_argument("--force", action="store_true",
                   help="replace the output if it exists and is an output of this command (default: refuse)")


def _video_parser(sub: Any) -> None:
    p = sub.add_parser(
        "import-video", help="turn a video file into a rosbag2, keeping its timing and aspect ratio",
        description="Any video OpenCV reads (mp4, mkv, avi) becomes a bag with the video's timing. Frames keep "
        "their aspect ratio: at their native size, or padded or cropped to --size (--fit); a CameraInfo of the frame "
        "written is stored once a second.")
    p.add_argument("video", type=Path, help="video file to read (anything OpenCV opens)")
    p.add_argument("out", type=Path, help="bag directory to create")
    p.add_argument("--fps", type=positive_float, default=None,
                   help="a fixed frame rate [Hz] instead of the video's timestamps (default: the timestamps)")
    p.add_argument("--fit", choices=("pad", "crop", "none"), default="none",
                   help="none: the video's native size (the front end scales frames to its working size itself); "
                   "pad: the whole frame inside --size with black bars; crop: fill --size and cut the overhang "
                   "(default: %(default)s)")
    p.add_argument("--size", type=_size, default=(320, 240), metavar="WxH",
                   help="output frame size for --fit pad and crop (default: 320x240, the front end's working size)")
    p.add_argument("--focal", type=positive_float, default=None, metavar="PX",
                   help="the video's focal length in its own pixels, for CameraInfo (default: 0.8 x its width, "
                   "a 64 degree horizontal field of view)")
    p.add_argument("--annotations", type=existing_path, default=None,
                   help="CSV start_s,end_s,movement,label (seconds from the first frame) stored in the bag "
                   "as its ground-truth topic (default: none)")
    _storage_options(p, frames=False)
    p.set_defaults(func=_import_video)


def _yarp_parser(sub: Any) -> None:
    p = sub.add_parser(
        "import-yarp", help="turn yarpdatadumper image dumps into a rosbag2",
        description="A yarpdatadumper image dump (data.log, info.log and 00000000.ppm/.png/.jpg files) becomes a "
        "bag stamped by the dump's log, each frame at its native size. Lost frames (counter jumps, time gaps) are "
        "reported; a missing or unreadable image file is skipped and counted. More dumps of the same recording "
        "(the other eye, an annotated view) go on their own topics with --topic.")
    p.add_argument("dump", type=Path, metavar="DUMP_DIR", help="dump folder (holds data.log)")
    p.add_argument("out", type=Path, metavar="OUT_BAG", help="bag directory to create")
    p.add_argument("--image-topic", default="camera/image_raw",
                   help="topic of DUMP_DIR's frames (default: %(default)s)")
    p.add_argument("--topic", type=_topic_dir, action="append", default=[], metavar="NAME=DIR",
                   help="another dump on topic NAME, e.g. right/image_raw=dumps/right; repeat for more "
                   "(default: none)")
    p.add_argument("--rx-time", action="store_true",
                   help="stamp frames with the receiver's time (default: the sender's, when the dump logs it)")
    _storage_options(p)
    p.set_defaults(func=_import_yarp)


def _images_parser(sub: Any) -> None:
    p = sub.add_parser(
        "import-images", help="turn a folder of image files into a rosbag2",
        description="The png/jpg/ppm/pgm/bmp files of a folder, in name order (frame_2 before frame_10), become a "
        "bag at a fixed rate or at the stamps of a CSV, each frame at its native size.")
    p.add_argument("folder", type=Path, metavar="DIR", help="folder holding the image files")
    p.add_argument("out", type=Path, metavar="OUT_BAG", help="bag directory to create")
    timing = p.add_mutually_exclusive_group(required=True)
    timing.add_argument("--rate", type=positive_float, default=None, metavar="HZ",
                        help="frames at this fixed rate [Hz], from a fixed start time (no default: give --rate or "
                        "--stamps)")
    timing.add_argument("--stamps", type=existing_path, default=None, metavar="FILE.csv",
                        help="CSV with the columns file,stamp_s: each file's time in seconds (epoch seconds, or "
                        "seconds from the start when below 1e9); files not listed are skipped")
    p.add_argument("--image-topic", default="camera/image_raw", help="topic of the frames (default: %(default)s)")
    _storage_options(p)
    p.set_defaults(func=_import_images)


def _dataset_parser(sub: Any) -> None:
    p = sub.add_parser(
        "import-dataset", help="turn the lab dataset (cam_<N>/<participant>/<trial>/ dumps) into bags",
        description="Each trial folder of ROOT/cam_<N>/<participant>/ is a yarpdatadumper dump; every participant's "
        "trials go into one bag, in trial order, with the time between trials kept. Each trial's transport is "
        "found by the default front end: of the segments detected in the trial, the middle of three (reach, "
        "transport, return), else the longest; trials with no segment are not annotated. Writes OUT_DIR/<participant>/ "
        "(the bag, labelled trials' movements on ground_truth/movements), OUT_DIR/<participant>.csv and "
        "OUT_DIR/import-summary.txt.")
    p.add_argument("root", type=Path, metavar="ROOT", help="dataset root folder (holds cam_0, cam_1, ...)")
    p.add_argument("out", type=Path, metavar="OUT_DIR", help="folder to create, one bag per participant in it")
    p.add_argument("--camera", type=int, default=0, metavar="N", help="which camera's folder cam_<N> to import "
                   "(default: %(default)s)")
    p.add_argument("--trials", type=Path, default=None, metavar="FILE.xlsx",
                   help="the trial workbook (sheet 'Trial description': Trial Number, Carefulness C/NC, ...) that "
                   "labels the transports (default: none; the CSVs then hold unlabelled draft rows)")
    add_list_option(p, "--participants", metavar="NAME", help="only these participant folders", default="all")
    p.add_argument("--skip-familiarization", action="store_true",
                   help="leave out trials 1-16, the familiarization block (default: import them)")
    p.add_argument("--rx-time", action="store_true",
                   help="stamp frames with the receiver's time (default: the sender's, when the dumps log it)")
    p.add_argument("--workers", type=positive_int, default=2,
                   help="participants run through the front end in parallel (default: %(default)s)")
    _storage_options(p)
    p.set_defaults(func=_import_dataset)


def _import_video(args: argparse.Namespace) -> int:
    from carefulness_ros.cli.annotate_cmd import say_unlabelled
    from carefulness_ros.io.annotations import unlabelled_rows
    from carefulness_ros.io.video import video_to_bag

    if args.annotations:
        say_unlabelled("import-video", args.annotations, unlabelled_rows(args.annotations))
    summary = video_to_bag(args.video, args.out, fps=args.fps, annotations=args.annotations,
                           compressed=args.compressed, storage=args.storage, fit=args.fit, size=args.size,
                           focal_px=args.focal, force=args.force)
    print(summary.paragraph())
    return 0


def _import_yarp(args: argparse.Namespace) -> int:
    from carefulness_ros.io.image_folder import BagOptions
    from carefulness_ros.io.yarp import import_yarp

    summary = import_yarp([(args.image_topic, args.dump), *args.topic], args.out, rx_time=args.rx_time,
                          options=BagOptions(args.encoding, args.storage), force=args.force)
    print(summary.paragraph())
    return 0


def _import_images(args: argparse.Namespace) -> int:
    from carefulness_ros.io.image_folder import BagOptions, import_images

    summary = import_images(args.folder, args.out, rate_hz=args.rate, stamps=args.stamps, topic=args.image_topic,
                            options=BagOptions(args.encoding, args.storage), force=args.force)
    print(summary.paragraph())
    return 0


def _import_dataset(args: argparse.Namespace) -> int:
    from carefulness_ros.io.image_folder import BagOptions
    from carefulness_ros.io.lab_dataset import import_dataset

    summary = import_dataset(args.root, args.out, camera=args.camera, workbook=args.trials,
                             participants=args.participants, skip_familiarization=args.skip_familiarization,
                             rx_time=args.rx_time, options=BagOptions(args.encoding, args.storage), force=args.force,
                             workers=args.workers)
    print(summary.paragraph())
    return 0
