"""`ros2 bag record|play|info|reindex` for machines without rosbag2 (ROS 2 from PyPI wheels).

Same syntax as rosbag2 (Jazzy) for the options below, same bag layout (rosbag2 MCAP storage,
metadata.yaml version 9; see bag_format.py). Options marked "extension" are not in rosbag2.

  ros2 bag record [-a | TOPIC ...] [-e REGEX] [-x REGEX] [-o DIR] [--use-sim-time]
                  [--max-duration S] [--include-hidden-topics]
  ros2 bag play DIR|FILE [-r RATE] [-l] [--topics T ...] [--start-offset S] [--clock [HZ]]
                [-d DELAY] [--qos-profile-overrides-path FILE] [--wait-for-subscribers S]
  ros2 bag info DIR|FILE
  ros2 bag reindex DIR            (recover a bag whose recorder was killed)

Bad input (missing path, not a bag, unknown type, existing output folder): a one-line
error on stderr and exit code 2, nothing written.
"""

from __future__ import annotations

import argparse
from datetime import datetime
import sys
import time

from gaitnet_tools.bag_format import BagError, BagReader


def _size(n: float) -> str:
    for unit in ('B', 'KiB', 'MiB', 'GiB'):
        if n < 1024 or unit == 'GiB':
            return f'{n:.1f} {unit}' if unit != 'B' else f'{int(n)} B'
        n /= 1024
    return f'{n:.1f} GiB'


def _stamp(ns: int) -> str:
    sec, nsec = divmod(ns, 1_000_000_000)
    when = datetime.fromtimestamp(sec).strftime('%b %e %Y %H:%M:%S')
    return f'{when}.{nsec:09d} ({sec}.{nsec:09d})'


def info_text(path: str) -> str:
    """The `ros2 bag info` report (rosbag2 Jazzy layout)."""
    bag = BagReader(path)
    pad = ' ' * 19
    lines = [
        f'Files:             {bag.files[0].name}',
        *[f'{pad}{f.name}' for f in bag.files[1:]],
        f'Bag size:          {_size(bag.size_bytes)}',
        'Storage id:        mcap',
        f'ROS Distro:        {bag.ros_distro}',
        f'Duration:          {bag.duration_ns // 1_000_000_000}.'
        f'{bag.duration_ns % 1_000_000_000:09d}s',
        f'Start:             {_stamp(bag.start_ns)}',
        f'End:               {_stamp(bag.end_ns)}',
        f'Messages:          {bag.message_count}',
    ]
    topics = [f'Topic: {t.name} | Type: {t.type} | Count: {t.message_count} | '
              f'Serialization Format: {t.serialization_format}'
              for t in sorted(bag.topics.values(), key=lambda t: t.name)]
    lines.append('Topic information: ' + (f'\n{pad}'.join(topics)))
    lines += ['Services:          0', 'Service information: ']
    return '\n'.join(lines)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog='ros2 bag', description='Various rosbag related sub-commands')
    verbs = p.add_subparsers(dest='verb', metavar='Call `ros2 bag <command> -h` for more '
                                                  'detailed usage.')

    rec = verbs.add_parser('record', help='Record ROS data to a bag')
    rec.add_argument('topics', nargs='*', help='List of topics to record')
    rec.add_argument('-a', '--all', '--all-topics', dest='all', action='store_true',
                     help='Record all topics (new ones are discovered while recording)')
    rec.add_argument('-e', '--regex', help='Record only topics matching the regular expression')
    rec.add_argument('-x', '--exclude-regex', help='Exclude topics matching the expression')
    rec.add_argument('--include-hidden-topics', action='store_true',
                     help='Also record hidden topics (a name part starting with _)')
    rec.add_argument('-o', '--output', help='Destination folder of the bag '
                     '(default: rosbag2_YYYY_MM_DD-HH_MM_SS); must not exist')
    rec.add_argument('-s', '--storage', default='mcap', choices=['mcap'],
                     help='Storage identifier (only mcap)')
    rec.add_argument('--use-sim-time', action='store_true',
                     help='Stamp messages with /clock time (default: sim time if /clock is '
                          'published when recording starts, else the system clock)')
    rec.add_argument('--max-duration', type=float, default=None, metavar='S',
                     help='(extension) stop recording after S seconds of wall time')

    play = verbs.add_parser('play', help='Play back ROS data from a bag')
    play.add_argument('bag_path', help='Bag folder or .mcap file to play')
    play.add_argument('-s', '--storage', default='mcap', choices=['mcap'])
    play.add_argument('-r', '--rate', type=float, default=1.0,
                      help='Rate at which to play back messages (1.0 = as recorded)')
    play.add_argument('--topics', nargs='+', default=None, help='Topics to replay')
    play.add_argument('-l', '--loop', action='store_true', help='Play the bag in a loop')
    play.add_argument('--clock', type=float, nargs='?', const=40.0, default=0.0, metavar='HZ',
                      help='Publish /clock at HZ (40 if given without a value)')
    play.add_argument('--start-offset', type=float, default=0.0, metavar='S',
                      help='Start S seconds into the bag')
    play.add_argument('-d', '--delay', type=float, default=0.0, metavar='S',
                      help='Sleep S seconds before playing')
    play.add_argument('--qos-profile-overrides-path', default=None, metavar='FILE',
                      help='YAML of topic -> QoS policies (history, depth, reliability, '
                           'durability, ...) that replace the recorded QoS of those topics')
    play.add_argument('--wait-for-subscribers', type=float, default=0.0, metavar='S',
                      help='(extension) wait up to S seconds for every played topic to have '
                           'a subscriber before starting, and pause after the first message '
                           'of each reliable topic until every subscriber acknowledged it')
    play.add_argument('--disable-keyboard-controls', action='store_true',
                      help='Accepted for compatibility (there are no keyboard controls)')

    info = verbs.add_parser('info', help='Print information about a bag to the screen')
    info.add_argument('bag_path', help='Bag folder or .mcap file')
    info.add_argument('-s', '--storage', default='mcap', choices=['mcap'])

    reindex = verbs.add_parser('reindex', help='Recover a bag whose recorder was killed and '
                                               'rebuild its metadata.yaml')
    reindex.add_argument('bag_directory')
    reindex.add_argument('-s', '--storage', default='mcap', choices=['mcap'])
    return p


def _run(args: argparse.Namespace) -> int:
    if args.verb == 'info':
        print(info_text(args.bag_path))
        problems = BagReader(args.bag_path).corrupt_chunks()
        if problems:
            raise BagError(f'{len(problems)} corrupt chunk(s); messages in them are lost:\n  '
                           + '\n  '.join(problems))
        return 0
    if args.verb == 'record':
        from gaitnet_tools.bag_record import record

        if not (args.all or args.topics or args.regex):
            raise BagError('Need to specify topics, --regex or --all')
        if args.all and args.topics:
            raise BagError('Specify either --all or topics, not both')
        output = args.output or time.strftime('rosbag2_%Y_%m_%d-%H_%M_%S')
        return record(output, None if (args.all or args.regex) else args.topics,
                      args.max_duration, args.use_sim_time, args.include_hidden_topics,
                      args.regex, args.exclude_regex)
    if args.verb == 'play':
        from gaitnet_tools.bag_play import play

        return play(args.bag_path, args.rate, args.loop, args.topics, args.start_offset,
                    args.clock, args.delay, args.wait_for_subscribers,
                    args.qos_profile_overrides_path)
    from gaitnet_tools.bag_recover import main as reindex_main

    return reindex_main([args.bag_directory])


def main(argv: list[str]) -> int:
    """Entry point of `ros2 bag ...` (argv without 'bag'); returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.verb is None:
        parser.print_help(sys.stderr)
        return 2
    try:
        return _run(args)
    except BagError as exc:
        print(f'[ERROR] [ros2bag]: {exc}', file=sys.stderr)
        return exc.code
    except KeyboardInterrupt:
        return 0


if __name__ == '__main__':
    sys.exit(main(sys.argv[1:]))
