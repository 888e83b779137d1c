//! The `uibo` command-line tool (in progress).

fn main() {
    println!("uibo {}", env!("CARGO_PKG_VERSION"));
}
