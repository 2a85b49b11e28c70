//! The migrations are embedded at compile time (`sqlx::migrate!`): rebuild when one is added
//! or changed, not only when a source file is.
fn main() {
    println!("cargo:rerun-if-changed=migrations");
}
