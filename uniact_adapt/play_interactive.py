"""`uniact-adapt play --interactive`: a person picks each next universal action at the keyboard.

One entry a line from a text stream (the terminal, or io.StringIO in a test); after each code
it writes what the head's cameras now see to a PNG and prints the code, the TCP pose and that
PNG's path. Each code is played exactly as `--codes` plays it (play.CodePlayer).
"""

from __future__ import annotations

from pathlib import Path
from typing import TextIO

from uniact_adapt.extractors.codebook import NUM_CODES
from uniact_adapt.play import CodePlayer, PlayReport, playing, write_png
from uniact_adapt.policy import Policy

VIEW_FILE = "play-current.png"
QUIT = ("q", "quit")
KEYS = f"a code 0-{NUM_CODES - 1} plays it, Enter repeats the last code, q (or Ctrl-D) quits"


def play_interactive(
    policy: Policy,
    entries: TextIO,
    screen: TextIO,
    out: Path,
    *,
    seed: int | None = None,
    steps_per_code: int = 1,
    video: Path | None = None,
) -> PlayReport:
    """Play the codes read from `entries` until q or the end of the stream, showing each result
    on `screen`; the current view goes to `out`/play-current.png."""
    view = Path(out) / VIEW_FILE
    with playing(policy, seed=seed, steps_per_code=steps_per_code, video=video) as player:
        print(f"{policy.head_name}, seed {player.seed}, steps per code {steps_per_code}; keys: {KEYS}", file=screen)
        print("TCP: position in the first arm's base frame, gripper opening (0 closed, 1 open)", file=screen)
        _show(player, "start", view, screen)
        last = None
        while (code := _next_code(entries, screen, last)) is not None:
            player.play(code)
            _show(player, f"code {code:3d}", view, screen)
            last = code
    return player.report()


def _show(player: CodePlayer, label: str, view: Path, screen: TextIO) -> None:
    position = ", ".join(f"{v:+.3f}" for v in player.tcp_in_base())
    print(f"{label}: TCP [{position}] m, gripper {player.gripper():.2f}; view {write_png(player.view(), view)}", file=screen)


def _next_code(entries: TextIO, screen: TextIO, last: int | None) -> int | None:
    """The next code to play, asking again after a bad entry; None to quit."""
    while True:
        print("code> ", end="", file=screen, flush=True)
        try:
            line = entries.readline()
        except KeyboardInterrupt:  # Ctrl-C at the prompt quits like q: the video is kept
            line = ""
        if line and not entries.isatty():  # a terminal echoes what is typed: show piped entries alike
            print(line.rstrip("\n"), file=screen)
        if not line:  # the end of the stream (Ctrl-D)
            print(file=screen)
            return None
        entry = line.strip()
        if entry.lower() in QUIT:
            return None
        if not entry and last is not None:
            return last
        if entry.isdecimal() and int(entry) < NUM_CODES:  # isdigit would pass "²", which int() refuses
            return int(entry)
        complaint = "no code to repeat yet" if not entry else f"{entry!r} is not a code"
        print(f"{complaint}: {KEYS}", file=screen)
