"""Runs a command with a pseudo-terminal's master as its stdin and stdout
and prints the slave's path, so serial software can open the command as a
device (`mwr serve --serial /dev/pts/N`). Exits when the command does;
SIGTERM or SIGINT to it ends the command too.

Usage: python3 pty_bridge.py PATH_FILE -- COMMAND [ARGS...]
"""
import os
import signal
import subprocess
import sys
import tty

path_file, cmd = sys.argv[1], sys.argv[sys.argv.index("--") + 1:]
master, slave = os.openpty()
tty.setraw(slave)  # no echo, no line discipline: bytes as they are
with open(path_file, "w") as f:
    f.write(os.ttyname(slave) + "\n")
proc = subprocess.Popen(cmd, stdin=master, stdout=master)
os.close(master)
for sig in (signal.SIGTERM, signal.SIGINT):
    signal.signal(sig, lambda *_: proc.terminate())
sys.exit(proc.wait())
