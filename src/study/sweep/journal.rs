//! The crash journal of a sweep: every finished point is appended as one
//! checksummed record, written and `fsync`ed before the sweep moves on, so a
//! sweep (or shard) killed outright — `kill -9`, the out-of-memory killer, a
//! node that reboots, a batch system's time limit — loses at most the point
//! it was computing, and `--resume` continues from the journal with
//! byte-identical outputs.
//!
//! # File
//!
//! `FILE.journal` next to the sweep's first output file (`--json FILE`, else
//! `--csv`, `--plot`, `--record`): visible, so a user cleaning a batch
//! directory sees it. It is created when the sweep starts (truncating nothing
//! that another live process holds: the file is locked while a sweep writes
//! it) and deleted only after every output has been written and synced. A
//! sweep stopped by Ctrl-C, by an error or by a kill leaves it in place.
//!
//! One record per line, append-only:
//!
//! ```text
//! <payload length in bytes> <FNV-1a 64 of the payload, 16 hex digits> <payload>\n
//! ```
//!
//! The first payload is the header, `{"gridpoll_sweep_journal": 1,
//! "fingerprint": …, "shard": null | {"index", "count"}, "points_total": …,
//! "version": …}`; every later payload is one point exactly as the sweep's
//! JSON document holds it (compact JSON; serde_json's `float_roundtrip`
//! reads every number back bit for bit). Compact JSON never contains a raw
//! newline, so records are lines.
//!
//! # Recovery
//!
//! Records are only ever appended and each is synced before the next one is
//! written, so a crash can damage only the last record: a prefix of it (no
//! final newline, or a length or checksum that does not match). That torn
//! record is dropped (the file is truncated before it) and its point is
//! computed again. A damaged record with valid records after it is not a
//! crash's work, and a journal of another sweep or shard (another
//! fingerprint) is refused with one line: neither is touched.

use super::SweepError;
use serde_json::{json, Value};
use std::fs::{File, OpenOptions};
use std::io::{Read as _, Seek as _, SeekFrom, Write as _};
use std::path::{Path, PathBuf};

/// Version of the journal layout (`gridpoll_sweep_journal` key).
pub const JOURNAL_FORMAT: u64 = 1;

/// The journal next to `output`: `output` with `.journal` appended.
pub fn path_for(output: &Path) -> PathBuf {
    let mut s = output.as_os_str().to_owned();
    s.push(".journal");
    PathBuf::from(s)
}

/// What a journal belongs to: a journal is resumed only by the sweep and
/// shard that wrote it.
#[derive(Clone, Debug, PartialEq)]
pub struct JournalHeader {
    /// The sweep's fingerprint ([`super::Sweep::fingerprint`]).
    pub fingerprint: String,
    /// `Some((i, n))` for shard `i/n`.
    pub shard: Option<(usize, usize)>,
    /// Points of the whole grid.
    pub points_total: usize,
}

impl JournalHeader {
    fn to_json(&self) -> Value {
        json!({
            "gridpoll_sweep_journal": JOURNAL_FORMAT,
            "fingerprint": self.fingerprint,
            "shard": self.shard.map(|(i, n)| json!({"index": i, "count": n})),
            "points_total": self.points_total,
            "version": env!("CARGO_PKG_VERSION"),
        })
    }

    fn describe(&self) -> String {
        match self.shard {
            Some((i, n)) => format!("fingerprint {}, shard {i}/{n}", self.fingerprint),
            None => format!("fingerprint {}, unsharded", self.fingerprint),
        }
    }

    fn of_json(v: &Value) -> Option<JournalHeader> {
        if v["gridpoll_sweep_journal"] != json!(JOURNAL_FORMAT) {
            return None;
        }
        let shard = match &v["shard"] {
            Value::Null => None,
            s => Some((
                usize::try_from(s["index"].as_u64()?).ok()?,
                usize::try_from(s["count"].as_u64()?).ok()?,
            )),
        };
        Some(JournalHeader {
            fingerprint: v["fingerprint"].as_str()?.to_string(),
            shard,
            points_total: usize::try_from(v["points_total"].as_u64()?).ok()?,
        })
    }
}

/// FNV-1a, 64 bits, over a record's payload: detects a torn or damaged
/// record (not meant to resist forgery).
fn checksum(bytes: &[u8]) -> u64 {
    super::fnv1a(bytes)
}

/// One record line, newline included.
pub fn record_line(payload: &Value) -> String {
    let text = serde_json::to_string(payload).expect("JSON values serialise");
    format!("{} {:016x} {text}\n", text.len(), checksum(text.as_bytes()))
}

/// The valid records of a journal's bytes, in order, with the byte offset
/// where each starts; and where the torn tail (if any) starts.
#[derive(Debug, PartialEq)]
pub struct Parsed {
    /// `(offset, payload)` of every valid record.
    pub records: Vec<(usize, Value)>,
    /// Offset of a torn last record, dropped; `None` if the file ends cleanly.
    pub torn_at: Option<usize>,
}

/// Splits `bytes` into records. A bad record with nothing valid after it is
/// a torn tail; one followed by more lines is damage, reported with its
/// number (from 1) and offset.
pub fn parse(bytes: &[u8]) -> Result<Parsed, String> {
    let mut records = Vec::new();
    let mut at = 0;
    while at < bytes.len() {
        let Some(nl) = bytes[at..].iter().position(|&b| b == b'\n').map(|i| at + i) else {
            return Ok(Parsed {
                records,
                torn_at: Some(at),
            });
        };
        match record_payload(&bytes[at..nl]) {
            Some(v) => records.push((at, v)),
            None if nl + 1 == bytes.len() => {
                return Ok(Parsed {
                    records,
                    torn_at: Some(at),
                })
            }
            None => {
                return Err(format!(
                    "record {} (byte {at}) is damaged and is not the last one",
                    records.len() + 1
                ))
            }
        }
        at = nl + 1;
    }
    Ok(Parsed {
        records,
        torn_at: None,
    })
}

/// The payload of one line `LEN HASH JSON` if its length and checksum match.
fn record_payload(line: &[u8]) -> Option<Value> {
    let line = std::str::from_utf8(line).ok()?;
    let (len, rest) = line.split_once(' ')?;
    let (hash, text) = rest.split_once(' ')?;
    let len: usize = len.parse().ok()?;
    if hash.len() != 16 || text.len() != len {
        return None;
    }
    if u64::from_str_radix(hash, 16).ok()? != checksum(text.as_bytes()) {
        return None;
    }
    serde_json::from_str(text).ok()
}

/// An open journal, locked for this process, positioned at its end.
#[derive(Debug)]
pub struct Journal {
    file: File,
    path: PathBuf,
}

/// What [`Journal::resume`] found.
#[derive(Debug)]
pub struct Recovered {
    /// The finished points, in the order they were journaled.
    pub points: Vec<Value>,
    /// Bytes of a torn last record that were dropped (0 if none).
    pub torn_bytes: u64,
}

fn io_err(path: &Path, what: &str, e: std::io::Error) -> SweepError {
    SweepError::Failed(format!("gridpoll: journal {}: {what}: {e}", path.display()))
}

/// Opens (creating if missing) and locks `path` without truncating it.
fn open_locked(path: &Path) -> Result<File, SweepError> {
    let file = OpenOptions::new()
        .read(true)
        .write(true)
        .create(true)
        .truncate(false)
        .open(path)
        .map_err(|e| io_err(path, "cannot open", e))?;
    match file.try_lock() {
        Ok(()) => Ok(file),
        Err(std::fs::TryLockError::WouldBlock) => Err(SweepError::Input(format!(
            "gridpoll: {}: in use by another gridpoll process (it is locked); two sweeps must not write the same outputs",
            path.display()
        ))),
        Err(std::fs::TryLockError::Error(e)) => Err(io_err(path, "cannot lock", e)),
    }
}

/// Makes a directory entry (a created, renamed or removed file) durable.
fn sync_dir(path: &Path) {
    let dir = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    // Best effort: some file systems refuse to open or sync directories, and
    // the data itself is already synced.
    if let Ok(d) = File::open(dir) {
        let _ = d.sync_all();
    }
}

impl Journal {
    /// Starts a new journal at `path` (an old one is discarded): the header
    /// record, synced, and the file's directory entry synced.
    pub fn create(path: &Path, header: &JournalHeader) -> Result<Journal, SweepError> {
        let file = open_locked(path)?;
        file.set_len(0)
            .map_err(|e| io_err(path, "cannot truncate", e))?;
        let mut j = Journal {
            file,
            path: path.to_path_buf(),
        };
        j.append(&header.to_json())?;
        sync_dir(path);
        Ok(j)
    }

    /// Reopens the journal at `path` for the sweep `header` describes: its
    /// finished points (each an index of `expected`, none twice), the torn last
    /// record dropped from the file. A journal of another sweep or shard, or a
    /// damaged one, is refused (exit 2) and left as it is. A journal that
    /// holds not even a whole header (killed while creating it) starts anew.
    pub fn resume(
        path: &Path,
        header: &JournalHeader,
        expected: &[usize],
    ) -> Result<(Journal, Recovered), SweepError> {
        let mut file = open_locked(path)?;
        let mut bytes = Vec::new();
        file.read_to_end(&mut bytes)
            .map_err(|e| io_err(path, "cannot read", e))?;
        let name = path.display();
        let refuse = |why: String| {
            SweepError::Input(format!(
                "gridpoll: {name}: {why}; resume it with the command that wrote it, or start over with --force instead of --resume"
            ))
        };
        let parsed = parse(&bytes).map_err(&refuse)?;
        let Some((_, first)) = parsed.records.first() else {
            drop(file);
            let j = Journal::create(path, header)?;
            return Ok((
                j,
                Recovered {
                    points: Vec::new(),
                    torn_bytes: bytes.len() as u64,
                },
            ));
        };
        let found = JournalHeader::of_json(first)
            .ok_or_else(|| refuse("not a gridpoll sweep journal".into()))?;
        if &found != header {
            return Err(refuse(format!(
                "journal of a different sweep ({}; this sweep: {})",
                found.describe(),
                header.describe()
            )));
        }
        let mut seen = std::collections::BTreeSet::new();
        let mut points = Vec::with_capacity(parsed.records.len() - 1);
        for (k, (_, p)) in parsed.records.iter().enumerate().skip(1) {
            let index = p["index"]
                .as_u64()
                .and_then(|i| usize::try_from(i).ok())
                .filter(|i| expected.binary_search(i).is_ok())
                .ok_or_else(|| {
                    refuse(format!(
                        "record {} is not a point of this sweep (index {})",
                        k + 1,
                        p["index"]
                    ))
                })?;
            if !seen.insert(index) {
                return Err(refuse(format!("record {} repeats point {index}", k + 1)));
            }
            points.push(p.clone());
        }
        let torn_bytes = match parsed.torn_at {
            Some(at) => {
                file.set_len(at as u64)
                    .and_then(|_| file.sync_all())
                    .map_err(|e| io_err(path, "cannot drop the torn last record", e))?;
                (bytes.len() - at) as u64
            }
            None => 0,
        };
        file.seek(SeekFrom::End(0))
            .map_err(|e| io_err(path, "cannot seek", e))?;
        Ok((
            Journal {
                file,
                path: path.to_path_buf(),
            },
            Recovered { points, torn_bytes },
        ))
    }

    /// Appends one record and syncs it to disk before returning.
    pub fn append(&mut self, payload: &Value) -> Result<(), SweepError> {
        let line = record_line(payload);
        self.file
            .write_all(line.as_bytes())
            .and_then(|_| self.file.sync_data())
            .map_err(|e| io_err(&self.path, "cannot append", e))
    }

    /// Where the journal is.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Deletes the journal: call only once every output is written.
    pub fn remove(self) -> Result<(), SweepError> {
        let Journal { file, path } = self;
        drop(file);
        std::fs::remove_file(&path).map_err(|e| io_err(&path, "cannot delete", e))?;
        sync_dir(&path);
        Ok(())
    }
}

/// Reads a journal without opening it for writing (for `--resume` to say
/// what it will find, and for tests): the header and the finished points.
pub fn read(path: &Path) -> Result<(Option<JournalHeader>, Parsed), String> {
    let bytes = std::fs::read(path).map_err(|e| format!("{}: cannot read: {e}", path.display()))?;
    let parsed = parse(&bytes).map_err(|m| format!("{}: {m}", path.display()))?;
    let header = parsed
        .records
        .first()
        .and_then(|(_, v)| JournalHeader::of_json(v));
    Ok((header, parsed))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn header() -> JournalHeader {
        JournalHeader {
            fingerprint: "00112233aabbccdd".into(),
            shard: Some((2, 3)),
            points_total: 7,
        }
    }

    fn point(i: usize) -> Value {
        json!({"index": i, "label": format!("w={i}"), "rows": [{"mean_cost": 0.1 + i as f64 / 3.0, "ci": [1e-300, -2.5e17]}]})
    }

    #[test]
    fn records_read_back_bit_for_bit() {
        let mut text = record_line(&header().to_json());
        for i in [1, 4] {
            text.push_str(&record_line(&point(i)));
        }
        let p = parse(text.as_bytes()).unwrap();
        assert_eq!(p.torn_at, None);
        assert_eq!(JournalHeader::of_json(&p.records[0].1), Some(header()));
        assert_eq!(p.records[1].1, point(1));
        assert_eq!(p.records[2].1, point(4));
        assert_eq!(
            serde_json::to_string(&p.records[2].1).unwrap(),
            serde_json::to_string(&point(4)).unwrap()
        );
    }

    #[test]
    fn a_torn_last_record_is_dropped_at_every_cut() {
        let mut full = record_line(&header().to_json());
        full.push_str(&record_line(&point(1)));
        let keep = full.len();
        full.push_str(&record_line(&point(4)));
        let bytes = full.as_bytes();
        // Every prefix that cuts into the last record, newline excluded.
        for cut in keep..bytes.len() {
            let p = parse(&bytes[..cut]).unwrap();
            assert_eq!(p.records.len(), 2, "cut at {cut}");
            assert_eq!(p.torn_at, if cut == keep { None } else { Some(keep) });
        }
        // A complete last line whose bytes were damaged is torn too.
        let mut damaged = bytes.to_vec();
        damaged[keep + 30] ^= 0x20;
        assert_eq!(parse(&damaged).unwrap().torn_at, Some(keep));
        // Zeros after a crash (a file system that extended the file first).
        let mut zeros = bytes[..keep].to_vec();
        zeros.extend([0u8; 100]);
        assert_eq!(parse(&zeros).unwrap().torn_at, Some(keep));
    }

    #[test]
    fn damage_before_the_last_record_is_an_error() {
        let mut full = record_line(&header().to_json());
        let at = full.len();
        full.push_str(&record_line(&point(1)));
        full.push_str(&record_line(&point(4)));
        let mut bytes = full.into_bytes();
        bytes[at + 25] ^= 0x01;
        let e = parse(&bytes).unwrap_err();
        assert_eq!(
            e,
            format!("record 2 (byte {at}) is damaged and is not the last one")
        );
    }

    #[test]
    fn resume_checks_the_sweep_and_truncates_the_torn_tail() {
        let dir = tempfile::tempdir().unwrap();
        let path = path_for(&dir.path().join("out.json"));
        assert!(path.ends_with("out.json.journal"));
        let mut j = Journal::create(&path, &header()).unwrap();
        j.append(&point(1)).unwrap();
        j.append(&point(4)).unwrap();
        drop(j);
        let clean = std::fs::read(&path).unwrap();
        let mut torn = clean.clone();
        torn.extend_from_slice(&record_line(&point(7)).as_bytes()[..40]);
        std::fs::write(&path, &torn).unwrap();

        // Another sweep's (or shard's) journal is refused and left alone.
        let other = JournalHeader {
            shard: Some((1, 3)),
            ..header()
        };
        let e = Journal::resume(&path, &other, &[0, 3, 6]).unwrap_err();
        assert!(
            e.to_string().contains("journal of a different sweep")
                && e.to_string().contains("shard 2/3")
                && e.to_string().contains("shard 1/3"),
            "{e}"
        );
        assert_eq!(std::fs::read(&path).unwrap(), torn);
        // A point outside the shard is refused.
        let e = Journal::resume(&path, &header(), &[1, 7]).unwrap_err();
        assert!(e.to_string().contains("not a point of this sweep"), "{e}");

        let (mut j, rec) = Journal::resume(&path, &header(), &[1, 4, 7]).unwrap();
        assert_eq!(rec.points, vec![point(1), point(4)]);
        assert_eq!(rec.torn_bytes, 40);
        assert_eq!(std::fs::read(&path).unwrap(), clean, "torn tail dropped");
        // While it is open, a second process (here: a second open) is refused.
        let e = Journal::resume(&path, &header(), &[1, 4, 7]).unwrap_err();
        assert!(e.to_string().contains("locked"), "{e}");
        j.append(&point(7)).unwrap();
        drop(j);
        let (_, p) = read(&path).unwrap();
        assert_eq!(p.records.len(), 4);
        assert_eq!(p.records[3].1, point(7));

        // A journal killed before its header was whole starts anew.
        std::fs::write(&path, &clean[..10]).unwrap();
        let (j, rec) = Journal::resume(&path, &header(), &[1, 4, 7]).unwrap();
        assert!(rec.points.is_empty());
        assert_eq!(rec.torn_bytes, 10);
        j.remove().unwrap();
        assert!(!path.exists());
    }
}
