//! `sqlx::migrate!` embeds the files of `../migrations` at compile time; without this, cargo
//! would not notice a new or edited migration and the binary would carry the old schema.

fn main() {
    println!("cargo:rerun-if-changed=../migrations");
}
