//! `smg display` refusing to run: no X display, an X display with nothing
//! behind it, a bad option, a port in use. Each is one line on stderr and
//! a non-zero exit, never a toolkit abort.

mod support;

use std::process::{Command, Output};

use support::data::one_line_error;
use support::display::{Xvfb, SMG};

fn run(args: &[&str], display: Option<&str>) -> Output {
    let mut c = Command::new(SMG);
    c.arg("display").args(args).env_remove("DISPLAY");
    if let Some(d) = display {
        c.env("DISPLAY", d);
    }
    c.output().unwrap()
}

#[test]
fn unset_display_is_one_line_and_a_failure() {
    let out = run(&["--listen", "127.0.0.1:0"], None);
    one_line_error(&out, "no X display: DISPLAY is not set");
    assert_eq!(out.status.code(), Some(1));
}

#[test]
fn a_display_with_no_server_is_one_line_and_a_failure() {
    let out = run(&["--listen", "127.0.0.1:0"], Some(":64996"));
    one_line_error(&out, "no X server at DISPLAY=:64996");
    let out = run(&["--listen", "127.0.0.1:0"], Some("garbage"));
    one_line_error(&out, "DISPLAY \"garbage\" is not an X display name");
    let out = run(&["--listen", "127.0.0.1:0"], Some(""));
    one_line_error(&out, "DISPLAY is not set");
}

#[test]
fn a_bad_screen_size_is_named() {
    let out = run(&["--screen", "big"], Some(":0"));
    one_line_error(&out, "screen size \"big\" is not WxH");
    assert_eq!(out.status.code(), Some(2));
}

#[test]
fn a_port_in_use_is_named() {
    let Some(x) = Xvfb::start("a_port_in_use_is_named", 320, 240) else {
        return;
    };
    let busy = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let addr = busy.local_addr().unwrap().to_string();
    let out = run(&["--listen", &addr], Some(&x.display));
    one_line_error(&out, &format!("cannot listen on {addr}"));
}
