"""Stand-in pose_generator (see fake_nodes/_common.py)."""

from fake_nodes._common import main

if __name__ == '__main__':
    main('pose_generator')
