//! `formation control` reads its input in bounded pieces: an overlong line is not held in
//! memory, and a request with more robots than the formation has costs nothing per extra
//! entry. A counting global allocator tracks the peak of live heap bytes while `serve`
//! runs.

use formation_scenario::Scenario;
use formation_scenario::control::{MAX_LINE_BYTES, control_loop, serve};
use serde_json::Value;
use std::io::{BufReader, Read};

mod common;
use common::alloc::{Counting, peak_bytes_during};

#[global_allocator]
static GLOBAL: Counting = Counting;

/// Runs `serve` on the paper's loop; returns the replies and the peak of heap bytes
/// allocated (and still live) during the run.
fn serve_tracked(input: impl std::io::BufRead) -> (Vec<Value>, usize) {
    let mut control = control_loop(&Scenario::paper()).unwrap();
    let mut out = Vec::with_capacity(1 << 16);
    let (session, peak) = peak_bytes_during(|| serve(&mut control, "paper", input, &mut out));
    session.unwrap();
    let replies = String::from_utf8(out)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    (replies, peak)
}

/// `len` blanks, a newline, then a valid request: generated as it is read.
struct Blanks {
    left: usize,
    tail: std::io::Cursor<Vec<u8>>,
}

impl Read for Blanks {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        if self.left == 0 {
            return self.tail.read(buf);
        }
        let n = buf.len().min(self.left);
        buf[..n].fill(b' ');
        self.left -= n;
        Ok(n)
    }
}

const REQUEST: &str = r#"{"t":0.0,"robots":[{"x":0.0,"y":-0.3,"psi":0.0,"u":0.0,"w":0.0},{"x":-1.0,"y":1.5,"psi":0.0,"u":0.0,"w":0.0}]}"#;

/// A 64 MiB line is skipped without being buffered: the peak stays a few MiB.
#[test]
fn an_overlong_line_is_not_held_in_memory() {
    let input = BufReader::with_capacity(
        1 << 16,
        Blanks {
            left: 64 << 20,
            tail: std::io::Cursor::new(format!("x\n{REQUEST}\n").into_bytes()),
        },
    );
    let (replies, peak) = serve_tracked(input);
    assert_eq!(replies.len(), 3, "{replies:?}");
    assert!(
        replies[1]["error"]
            .as_str()
            .unwrap()
            .contains("longer than")
    );
    assert!(replies[2]["commands"].is_array(), "{}", replies[2]);
    assert!(
        peak < 3 * MAX_LINE_BYTES,
        "peak {peak} bytes for a 64 MiB line (limit {MAX_LINE_BYTES})"
    );
}

/// A request with 20 000 robot entries for a formation of 2 is refused, and the entries
/// beyond the formation's robots are not stored: the peak stays within the line buffer
/// (the line itself is ~0.7 MB).
#[test]
fn extra_robot_entries_are_not_allocated() {
    let entry = r#"{"x":0.0,"y":-0.3,"psi":0.0,"u":0.0,"w":0.0}"#;
    let entries = vec![entry; 20_000].join(",");
    let line = format!("{{\"t\":0.0,\"robots\":[{entries}]}}\n");
    assert!(line.len() < MAX_LINE_BYTES);
    let (replies, peak) = serve_tracked(line.as_bytes());
    assert_eq!(replies.len(), 2);
    let msg = replies[1]["error"].as_str().unwrap();
    assert!(
        msg.contains("20000 entries") && msg.contains("2 robots"),
        "{msg}"
    );
    assert!(
        peak < 2 * line.len() + (64 << 10),
        "peak {peak} bytes for a line of {} bytes",
        line.len()
    );
}
