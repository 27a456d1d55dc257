"""A warning at server start when the SQLite file lies on a network file system."""

import logging

from regrow.server import db

MOUNTS = "\n".join([
    "22 28 0:21 / / rw,relatime - ext4 /dev/vda rw",
    "30 22 0:40 / /home rw,relatime - nfs4 fileserver:/home rw,vers=4.2",
    "31 30 0:41 / /home/alice/local\\040disk rw - xfs /dev/vdb rw",
    "32 22 0:42 / /scratch rw - lustre mds@tcp:/scratch rw",
])


def test_the_mount_with_the_longest_point_that_holds_the_path_wins():
    assert db.filesystem_of("/home/alice/regrow.db", MOUNTS) == "nfs4"
    assert db.filesystem_of("/home/alice/local disk/regrow.db", MOUNTS) == "xfs"  # \040
    assert db.filesystem_of("/homework/regrow.db", MOUNTS) == "ext4"  # not under /home
    assert db.filesystem_of("/scratch/x/regrow.db", MOUNTS) == "lustre"
    assert db.filesystem_of("/tmp/regrow.db", MOUNTS) == "ext4"


def test_the_warning_names_the_file_and_the_way_out_and_stays_quiet_on_local_disks():
    said = db.sqlite_file_warning("sqlite:////home/alice/regrow.db", MOUNTS)
    assert "/home/alice/regrow.db" in said and "nfs4" in said and "PostgreSQL" in said
    assert db.sqlite_file_warning("sqlite:////tmp/regrow.db", MOUNTS) is None
    assert db.sqlite_file_warning("sqlite:////scratch/r.db", MOUNTS) is not None
    assert db.sqlite_file_warning("sqlite://", MOUNTS) is None  # in memory
    assert db.sqlite_file_warning("sqlite:///:memory:", MOUNTS) is None
    assert db.sqlite_file_warning("postgresql+psycopg://u@h/db", MOUNTS) is None


def test_the_server_logs_it_at_start(make_client, tmp_path, monkeypatch, caplog):
    fake = tmp_path / "mountinfo"
    fake.write_text(f"22 28 0:21 / / rw - ext4 /dev/vda rw\n"
                    f"40 22 0:50 / {tmp_path} rw - nfs fs:/export rw\n")
    monkeypatch.setattr(db, "MOUNTINFO", fake)
    with caplog.at_level(logging.WARNING):
        make_client(f"sqlite:///{tmp_path}/regrow.db")
    assert any("network file system (nfs)" in r.getMessage() for r in caplog.records)
