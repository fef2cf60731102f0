"""``letvic keys`` writes an Ed25519 pair (private key 0600) that signs and verifies; bad key files are named errors."""

import os
import stat

import pytest

from letvic.cli import main
from letvic.errors import ConfigError, DataFormatError
from letvic.runtime.keys import load_signing_key, load_trusted_key, write_key_pair


def test_the_command_writes_a_pair_that_signs_and_verifies(tmp_path, capsys):
    assert main(["keys", "--out", str(tmp_path / "k")]) == 0
    private, public = tmp_path / "k" / "roadside.key", tmp_path / "k" / "roadside.pub"
    assert stat.S_IMODE(os.stat(private).st_mode) == 0o600
    signing, trusted = load_signing_key(private), load_trusted_key(public)
    assert signing.key_id == trusted.key_id and len(trusted.key_id) == 8
    assert trusted.key_id.hex() in capsys.readouterr().out
    signature = signing.sign(b"features")
    assert trusted.verifies(signature, b"features") and not trusted.verifies(signature, b"feature5")


def test_an_existing_pair_is_kept_unless_forced(tmp_path, capsys):
    write_key_pair(tmp_path)
    before = load_trusted_key(tmp_path / "roadside.pub").key_id
    assert main(["keys", "--out", str(tmp_path)]) == 1
    assert "--force" in capsys.readouterr().err
    assert load_trusted_key(tmp_path / "roadside.pub").key_id == before
    assert main(["keys", "--out", str(tmp_path), "--force"]) == 0
    assert load_trusted_key(tmp_path / "roadside.pub").key_id != before
    with pytest.raises(ConfigError, match="plain file name"):
        write_key_pair(tmp_path, "../x")


def test_bad_key_files_are_named(tmp_path):
    private, public = write_key_pair(tmp_path)
    with pytest.raises(DataFormatError, match="does not exist"):
        load_trusted_key(tmp_path / "nope.pub")
    (tmp_path / "junk.pub").write_text("not a key")
    with pytest.raises(DataFormatError, match="junk.pub"):
        load_trusted_key(tmp_path / "junk.pub")
    with pytest.raises(DataFormatError, match="public key"):
        load_trusted_key(private)  # a private key where a public one is expected
    os.chmod(private, 0o644)
    with pytest.raises(ConfigError, match="chmod 600"):
        load_signing_key(private)
