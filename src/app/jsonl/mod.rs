//! `psac model <op>`: a JSON-lines scripting and cross-checking interface to the model.
//!
//! One JSON object per input line, one JSON object per output line, in order. A line that does
//! not parse or fails a check gets `{"error": "..."}` and the rest go on: a line that is not
//! UTF-8, a value out of range, a result that overflows (a non-finite number anywhere but an
//! infinite distance with no wires, which is written as `null`). All numbers are plain JSON
//! floats (shortest round-trip form).
//!
//! The parts: the input lines' types and how they resolve against the config (`input.rs`),
//! the checks on inputs and results (`check.rs`), the float64 model's evaluation
//! ([`eval_line`], [`run`]) and the kernels' batched one ([`run_gpu`]).

mod check;
mod cpu;
#[cfg(test)]
mod fuzz;
mod gpu;
mod input;

#[cfg(test)]
use cpu::eval_line;
pub use cpu::run;
pub use gpu::run_gpu;

use std::io::BufRead;

/// The lines of `input`, one item per line (ended by `\n` or `\r\n`; the last one may be
/// unterminated), read as bytes: a line that is not UTF-8, or longer than the limit, is an
/// `Err` with the reason and the lines after it are read as usual (a line over the limit is
/// skipped without being held in memory). Only I/O errors end it.
pub struct Lines<R> {
    input: R,
    buf: Vec<u8>,
    max: usize,
}

/// The longest line `psac model` and `psac plan --serve` read (bytes); a longer one gets an
/// error line and the stream goes on.
pub const MAX_LINE: usize = 1 << 20;

/// The lines of `input` (see [`Lines`]), each at most [`MAX_LINE`] bytes.
pub fn lines<R: BufRead>(input: R) -> Lines<R> {
    lines_bounded(input, MAX_LINE)
}

/// The lines of `input` (see [`Lines`]), each at most `max` bytes.
pub fn lines_bounded<R: BufRead>(input: R, max: usize) -> Lines<R> {
    Lines {
        input,
        buf: Vec::new(),
        max,
    }
}

impl<R: BufRead> Iterator for Lines<R> {
    type Item = std::io::Result<Result<String, String>>;

    fn next(&mut self) -> Option<Self::Item> {
        self.buf.clear();
        let (mut any, mut over) = (false, false);
        loop {
            let avail = match self.input.fill_buf() {
                Ok(b) => b,
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
                Err(e) => return Some(Err(e)),
            };
            if avail.is_empty() {
                break;
            }
            any = true;
            let (n, ended) = match avail.iter().position(|&b| b == b'\n') {
                Some(i) => (i + 1, true),
                None => (avail.len(), false),
            };
            if !over {
                if self.buf.len().saturating_add(n) > self.max.saturating_add(2) {
                    over = true;
                    self.buf = Vec::new();
                } else {
                    self.buf.extend_from_slice(&avail[..n]);
                }
            }
            self.input.consume(n);
            if ended {
                break;
            }
        }
        if !any {
            return None;
        }
        if self.buf.last() == Some(&b'\n') {
            self.buf.pop();
            if self.buf.last() == Some(&b'\r') {
                self.buf.pop();
            }
        }
        // Over the limit while reading (the line's end not kept), or once its end is off.
        if over || self.buf.len() > self.max {
            return Some(Ok(Err(format!(
                "malformed input: the line is longer than {} bytes",
                self.max
            ))));
        }
        let bytes = std::mem::take(&mut self.buf);
        Some(Ok(String::from_utf8(bytes).map_err(|e| {
            format!("malformed input: the line is not UTF-8 ({e})")
        })))
    }
}

/// The operations `psac model` offers.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Op {
    /// `{"q":[6]}` → `{"points":[[x,y,z] ×7]}`.
    Fk,
    /// `{"p1","q1","p2","q2"}` → `{"distance":d}`.
    Segdist,
    /// Boundary conditions, `a6`, `T`, `t:[...]` → coefficients and θ, θ̇, θ̈ at each t.
    Sextic,
    /// `{"x":[7]}` (optional `q_s`, `q_g`, `wires`) → eq. 10 and its parts.
    Fitness,
    /// `{"q_l":[6],"q":[6]}` (optional `q_g`, `wires`) → reward, kind, terminated, d.
    Reward,
}

impl Op {
    /// The op's name on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Op::Fk => "fk",
            Op::Segdist => "segdist",
            Op::Sextic => "sextic",
            Op::Fitness => "fitness",
            Op::Reward => "reward",
        }
    }

    /// Whether `--device gpu` evaluates this op with a kernel.
    pub fn has_kernel(self) -> bool {
        matches!(self, Op::Fk | Op::Segdist | Op::Fitness | Op::Reward)
    }
}
