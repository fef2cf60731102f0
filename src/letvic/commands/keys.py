"""Make an Ed25519 key pair for a roadside unit: its private key signs every message it sends, vehicles given its
public key accept those messages and no others.

Example:
  letvic keys --out keys/            # writes keys/roadside.key (mode 0600) and keys/roadside.pub
  letvic roadside --key keys/roadside.key ...      letvic vehicle --trust keys/roadside.pub ...
"""

from __future__ import annotations

import argparse


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.formatter_class = argparse.RawDescriptionHelpFormatter
    p.add_argument("--out", required=True, help="folder for NAME.key and NAME.pub (created)")
    p.add_argument("--name", default="roadside", help="file name of the pair (default roadside)")
    p.add_argument("--force", action="store_true", help="replace an existing pair of that name")


def run(args: argparse.Namespace) -> int:
    from letvic.runtime.keys import load_trusted_key, write_key_pair

    private, public = write_key_pair(args.out, args.name, overwrite=args.force)
    print(f"wrote {private} (private, mode 0600: give it to the roadside unit only) and {public} (public: give it "
          f"to the vehicles); key id {load_trusted_key(public).key_id.hex()}")
    return 0
