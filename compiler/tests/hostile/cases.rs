//! Hostile MJCF inputs, generated (nothing big is committed), shared by
//! `compiler/tests/hostile.rs` and `unimal_import/tests/hostile.rs`.

#![allow(dead_code)]

use std::panic::{catch_unwind, AssertUnwindSafe};

/// What a case must give.
#[derive(Clone, Copy, Debug)]
pub enum Expect {
    /// `Ok` or an error with a message.
    Any,
    /// `Ok`.
    Ok,
    /// An error whose message has each of these words.
    Err(&'static [&'static str]),
    /// An error whose message names the case's attribute.
    ErrAttr,
}

pub struct Case {
    pub name: String,
    pub text: String,
    pub expect: Expect,
    /// The attribute changed (for [`Expect::ErrAttr`]).
    pub attr: String,
}

pub fn case(name: impl Into<String>, text: impl Into<String>, expect: Expect) -> Case {
    Case { name: name.into(), text: text.into(), expect, attr: String::new() }
}

/// xorshift64*: seedable, no dependency.
pub struct Rng(u64);

impl Rng {
    pub fn new(seed: u64) -> Self {
        Rng(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1)
    }
    pub fn next(&mut self) -> u64 {
        let mut x = self.0;
        x ^= x >> 12;
        x ^= x << 25;
        x ^= x >> 27;
        self.0 = x;
        x.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }
    pub fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }
}

fn wrap(world: &str) -> String {
    format!("<mujoco><worldbody>{world}</worldbody></mujoco>")
}

/// `n` bodies, each inside the previous one.
pub fn nested_bodies(n: usize) -> String {
    let mut s = String::with_capacity(n * 14 + 100);
    s.push_str("<mujoco><worldbody>");
    for _ in 0..n {
        s.push_str("<body>");
    }
    s.push_str("<geom size=\"0.1\"/>");
    for _ in 0..n {
        s.push_str("</body>");
    }
    s.push_str("</worldbody></mujoco>");
    s
}

/// `n` default classes, each inside the previous one; a body uses the deepest
/// as its childclass.
pub fn nested_defaults(n: usize) -> String {
    let mut s = String::from("<mujoco><default>");
    for i in 0..n {
        s.push_str(&format!("<default class=\"c{i}\"><geom size=\"{}\"/>", 0.01 + i as f64 * 1e-4));
    }
    s.push_str(&"</default>".repeat(n));
    let last = n.saturating_sub(1);
    let cls = if n == 0 { String::new() } else { format!(" childclass=\"c{last}\"") };
    s.push_str(&format!("</default><worldbody><body{cls}><geom/></body></worldbody></mujoco>"));
    s
}

/// A chain of `n` bodies, body i using class c(i mod k) as childclass.
fn childclass_chain(n: usize, k: usize) -> String {
    let mut s = String::from("<mujoco><default>");
    for i in 0..k {
        s.push_str(&format!("<default class=\"c{i}\"><geom size=\"0.{}\"/><joint damping=\"{i}\"/></default>", i + 1));
    }
    s.push_str("</default><worldbody>");
    for i in 0..n {
        s.push_str(&format!("<body childclass=\"c{}\"><joint/><geom/>", i % k));
    }
    s.push_str(&"</body>".repeat(n));
    s.push_str("</worldbody></mujoco>");
    s
}

fn flat_bodies(n: usize) -> String {
    let mut s = String::with_capacity(n * 40);
    s.push_str("<mujoco><worldbody>");
    for _ in 0..n {
        s.push_str("<body><geom size=\"0.1\"/></body>");
    }
    s.push_str("</worldbody></mujoco>");
    s
}

/// Values put in place of every number, one attribute at a time.
const BAD_NUMBERS: [&str; 7] = ["nan", "NaN", "inf", "-inf", "infinity", "1e400", "-1e999"];
const EXTREME_NUMBERS: [&str; 5] = ["1e308", "-1e308", "1e-308", "0", "-1"];

/// Every attribute of `xml` that holds numbers, as (byte range of the value, attribute name, element).
fn numeric_attributes(xml: &str) -> Vec<(std::ops::Range<usize>, String, String)> {
    let doc = roxmltree::Document::parse(xml).expect("seed parses");
    let mut out = Vec::new();
    for n in doc.descendants().filter(|n| n.is_element()) {
        for a in n.attributes() {
            let v = a.value();
            let numeric = !v.trim().is_empty() && v.split_ascii_whitespace().all(|t| t.parse::<f64>().is_ok());
            if numeric {
                out.push((a.range_value(), a.name().to_string(), n.tag_name().name().to_string()));
            }
        }
    }
    out
}

/// NaN, infinities and extreme values in each numeric attribute of `seed`, first
/// number and whole value.
pub fn number_cases(seed_name: &str, seed: &str, out: &mut Vec<Case>) {
    for (range, attr, el) in numeric_attributes(seed) {
        let value = &seed[range.clone()];
        let first_len = value.split_ascii_whitespace().next().map_or(0, str::len);
        let lead = value.len() - value.trim_start().len();
        for bad in BAD_NUMBERS.iter().chain(EXTREME_NUMBERS.iter()) {
            let strict = BAD_NUMBERS.contains(bad);
            let mut t = seed.to_string();
            t.replace_range(range.start + lead..range.start + lead + first_len, bad);
            let expect = if strict { Expect::ErrAttr } else { Expect::Any };
            let mut c = case(format!("{seed_name}: <{el}> {attr}[0]={bad}"), t, expect);
            c.attr = attr.clone();
            out.push(c);
        }
        // The whole value: every number bad.
        let n = value.split_ascii_whitespace().count();
        let mut t = seed.to_string();
        t.replace_range(range.clone(), &vec!["nan"; n].join(" "));
        let mut c = case(format!("{seed_name}: <{el}> {attr}=nan..."), t, Expect::ErrAttr);
        c.attr = attr;
        out.push(c);
    }
}

/// Prefixes of `seed` at a stride that gives about `count` cases.
pub fn truncations(seed_name: &str, seed: &str, count: usize, out: &mut Vec<Case>) {
    let stride = (seed.len() / count).max(1);
    let mut k = 0;
    while k < seed.len() {
        let mut end = k;
        while !seed.is_char_boundary(end) {
            end -= 1;
        }
        out.push(case(format!("{seed_name}: first {end} bytes"), &seed[..end], Expect::Any));
        k += stride;
    }
}

/// Byte flips, insertions and deletions of `seed`, `count` of them.
pub fn mutations(seed_name: &str, seed: &str, count: usize, rng: &mut Rng, out: &mut Vec<Case>) {
    const BYTES: &[u8] = b"<>\"'=/ 0.-e9xq&;#\n\0\xff";
    for i in 0..count {
        let mut b = seed.as_bytes().to_vec();
        for _ in 0..1 + rng.below(4) {
            if b.is_empty() {
                break;
            }
            let k = rng.below(b.len());
            match rng.below(4) {
                0 => b[k] = BYTES[rng.below(BYTES.len())],
                1 => b.insert(k, BYTES[rng.below(BYTES.len())]),
                2 => {
                    let len = rng.below(64).min(b.len() - k);
                    b.drain(k..k + len);
                }
                _ => {
                    // Duplicate a span (repeated elements and names).
                    let len = rng.below(200).min(b.len() - k);
                    let span = b[k..k + len].to_vec();
                    let at = rng.below(b.len());
                    b.splice(at..at, span);
                }
            }
        }
        out.push(case(format!("{seed_name}: mutation {i}"), String::from_utf8_lossy(&b), Expect::Any));
    }
}

/// Depth, size and reference cases that need no seed.
pub fn structural_cases() -> Vec<Case> {
    let mut v = Vec::new();
    let deep = Expect::Err(&["nested more than 498 levels"]);
    v.push(case("bodies 20000 deep", nested_bodies(20_000), deep));
    v.push(case("bodies 497 deep (one past MuJoCo's limit)", nested_bodies(497), deep));
    // A geom in the deepest body: 495 bodies make 498 element levels.
    v.push(case("bodies 495 deep and a geom (MuJoCo loads it)", nested_bodies(495), Expect::Ok));
    v.push(case("defaults 5000 deep", nested_defaults(5000), deep));
    v.push(case("defaults 497 deep", nested_defaults(497), deep));
    v.push(case("defaults 495 deep (MuJoCo loads it)", nested_defaults(495), Expect::Ok));
    v.push(case("childclass chain 400 deep, 7 classes", childclass_chain(400, 7), Expect::Ok));
    v.push(case(
        "elements 20000 deep under <custom>",
        {
            let n = 20_000;
            format!("<mujoco><custom>{}{}</custom></mujoco>", "<a>".repeat(n), "</a>".repeat(n))
        },
        deep,
    ));
    v.push(case("10000 flat bodies", flat_bodies(10_000), Expect::Ok));
    v.push(case("10001 flat bodies", flat_bodies(10_001), Expect::Err(&["<body>", "more than 10000 bodies"])));
    v.push(case(
        "100001 geoms",
        wrap(&format!("<body>{}</body>", "<geom size=\"1\"/>".repeat(100_001))),
        Expect::Err(&["<geom>", "more than 100000"]),
    ));
    v.push(case(
        "10000 default classes",
        format!("<mujoco><default>{}</default></mujoco>", (0..10_000).map(|i| format!("<default class=\"k{i}\"/>")).collect::<String>()),
        Expect::Ok,
    ));
    v.push(case(
        "10001 default classes",
        format!("<mujoco><default>{}</default></mujoco>", (0..10_001).map(|i| format!("<default class=\"k{i}\"/>")).collect::<String>()),
        Expect::Err(&["<default>", "more than 10000 default classes"]),
    ));
    v.push(case(
        "1000001 XML nodes",
        format!("<mujoco><custom>{}</custom></mujoco>", "<a/>".repeat(1_000_001)),
        Expect::Err(&["more than 1000000 XML nodes"]),
    ));
    // Attributes with too many numbers: refused without reading them all.
    let million = "1 ".repeat(1_000_000);
    v.push(case(
        "pos with a million numbers",
        wrap(&format!("<body pos=\"{million}\"/>")),
        Expect::Err(&["<body>", "'pos'", "expected 3 numbers", "bytes)"]),
    ));
    v.push(case(
        "friction with a million numbers",
        wrap(&format!("<geom size=\"1\" friction=\"{million}\"/>")),
        Expect::Err(&["<geom>", "'friction'", "at most 3"]),
    ));
    v.push(case(
        "mass with a million numbers",
        wrap(&format!("<body><geom size=\"1\" mass=\"{million}\"/></body>")),
        Expect::Err(&["'mass'", "one number"]),
    ));
    let mega = "x".repeat(1 << 20);
    v.push(case("1 MB body name", wrap(&format!("<body name=\"{mega}\"><geom size=\"1\"/></body>")), Expect::Ok));
    v.push(case("1 MB number", wrap(&format!("<body pos=\"1{} 0 0\"/>", "0".repeat(1 << 20))), Expect::Err(&["'pos'", "finite"])));
    v.push(case("1 MB digits after the point", wrap(&format!("<body pos=\"0.{} 0 0\"/>", "1".repeat(1 << 20))), Expect::Ok));
    v.push(case("1 MB keyword", wrap(&format!("<geom type=\"{mega}\"/>")), Expect::Err(&["'type'", "bytes)"])));
    v.push(case(
        "1 MB unknown class",
        wrap(&format!("<body><geom class=\"{mega}\" size=\"1\"/></body>")),
        Expect::Err(&["'class'", "bytes)"]),
    ));
    v.push(case(
        "1 MB repeated body name",
        wrap(&format!("<body name=\"{mega}\"/><body name=\"{mega}\"/>")),
        Expect::Err(&["repeated body name", "bytes)"]),
    ));
    v.push(case(
        "1 MB unknown joint",
        format!("<mujoco><actuator><motor joint=\"{mega}\"/></actuator></mujoco>"),
        Expect::Err(&["unknown joint", "bytes)"]),
    ));
    v.push(case("1 MB eulerseq", format!("<mujoco><compiler eulerseq=\"{mega}\"/></mujoco>"), Expect::Err(&["'eulerseq'", "bytes)"])));
    v.push(case("1 MB comment", format!("<mujoco><!--{mega}--><worldbody/></mujoco>"), Expect::Ok));
    // <size>.
    for (attr, value, ok) in [
        ("njmax", "100000000000", false),
        ("njmax", "-5", false),
        ("njmax", "-1", true),
        ("njmax", "2147483648", false),
        ("nconmax", "-2", false),
        ("nconmax", "99999999999999999999999", false),
        ("nstack", "-9223372036854775808", false),
        ("nstack", "1e9", false),
        ("memory", "1000000000000000000000", false),
        ("memory", "100E", false),
        ("memory", "-5", false),
        ("memory", "1.5M", false),
        ("memory", "", false),
        ("memory", "10M", true),
        ("memory", "-1", true),
        ("memory", "7E", true),
    ] {
        let expect = if ok { Expect::Ok } else { Expect::Err(&["<size>"]) };
        v.push(case(format!("<size {attr}=\"{value}\">"), format!("<mujoco><size {attr}=\"{value}\"/><worldbody/></mujoco>"), expect));
    }
    // Dangling references.
    let refs: [(&str, String, &'static [&'static str]); 9] = [
        ("unknown class", wrap("<body><geom class=\"ghost\" size=\"1\"/></body>"), &["<geom>", "'class'", "ghost"]),
        ("unknown childclass", wrap("<body childclass=\"ghost\"/>"), &["<body>", "'childclass'", "ghost"]),
        (
            "unknown joint in actuator",
            "<mujoco><worldbody><body><joint name=\"a\"/><geom size=\"1\"/></body></worldbody><actuator><motor joint=\"ghost\"/></actuator></mujoco>".into(),
            &["<motor>", "'joint'", "ghost"],
        ),
        (
            "unknown body in exclude",
            "<mujoco><worldbody><body name=\"a\"/></worldbody><contact><exclude body1=\"a\" body2=\"ghost\"/></contact></mujoco>".into(),
            &["<exclude>", "'body2'", "ghost"],
        ),
        (
            "unknown geom in pair",
            "<mujoco><worldbody><geom name=\"g\" size=\"1\"/></worldbody><contact><pair geom1=\"ghost\" geom2=\"g\"/></contact></mujoco>".into(),
            &["<pair>", "'geom1'", "ghost"],
        ),
        ("unknown mesh", wrap("<body><geom type=\"mesh\" mesh=\"ghost\"/></body>"), &["<geom>", "mesh"]),
        ("unknown pair class", "<mujoco><worldbody><geom name=\"g\" size=\"1\"/></worldbody><contact><pair class=\"ghost\" geom1=\"g\" geom2=\"g\"/></contact></mujoco>".into(), &["<pair>", "'class'", "ghost"]),
        ("missing include", "<mujoco><include file=\"/nonexistent/ghost.xml\"/></mujoco>".into(), &["<include>", "'file'", "ghost.xml"]),
        ("nested default without class", "<mujoco><default><default/></default></mujoco>".into(), &["<default>", "'class'"]),
    ];
    for (name, text, words) in refs {
        v.push(case(name, text, Expect::Err(words)));
    }
    // Duplicate names.
    for (kind, body) in [
        ("body", "<body name=\"x\"/><body name=\"x\"/>"),
        ("joint", "<body><joint name=\"x\"/><joint name=\"x\"/><geom size=\"1\"/></body>"),
        ("geom", "<geom name=\"x\" size=\"1\"/><geom name=\"x\" size=\"1\"/>"),
        ("site", "<site name=\"x\"/><site name=\"x\"/>"),
    ] {
        v.push(case(format!("duplicate {kind} name"), wrap(body), Expect::Err(&["repeated", "'x'"])));
    }
    v.push(case(
        "duplicate actuator name",
        "<mujoco><worldbody><body><joint name=\"j\"/><geom size=\"1\"/></body></worldbody><actuator><motor name=\"x\" joint=\"j\"/><motor name=\"x\" joint=\"j\"/></actuator></mujoco>",
        Expect::Err(&["<motor>", "repeated actuator name 'x'"]),
    ));
    v.push(case(
        "duplicate default class",
        "<mujoco><default><default class=\"x\"/><default class=\"x\"/></default></mujoco>",
        Expect::Err(&["<default>", "repeated default class 'x'"]),
    ));
    v.push(case("duplicate attribute", wrap("<geom size=\"1\" size=\"2\"/>"), Expect::Err(&["malformed XML"])));
    // Encodings and empties.
    v.push(case("empty file", "", Expect::Err(&["malformed XML"])));
    v.push(case("whitespace only", " \n\t ", Expect::Err(&["malformed XML"])));
    v.push(case("BOM", "\u{feff}<mujoco><worldbody/></mujoco>", Expect::Ok));
    v.push(case("NUL bytes", "<mujoco>\0<worldbody/></mujoco>", Expect::Err(&["malformed XML"])));
    v.push(case("DTD entity bomb", "<?xml version=\"1.0\"?><!DOCTYPE m [<!ENTITY a \"aaaaaaaaaa\"><!ENTITY b \"&a;&a;&a;&a;&a;&a;&a;&a;&a;&a;\"><!ENTITY c \"&b;&b;&b;&b;&b;&b;&b;&b;&b;&b;\">]><mujoco model=\"&c;\"/>", Expect::Err(&["malformed XML"])));
    let utf16: String = "<mujoco><worldbody/></mujoco>".encode_utf16().flat_map(u16::to_le_bytes).map(char::from).collect();
    v.push(case("UTF-16 read as Latin-1", format!("\u{ff}\u{fe}{utf16}"), Expect::Err(&["malformed XML"])));
    v.push(case("not XML", "{\"mujoco\": 1}", Expect::Err(&["malformed XML"])));
    v.push(case("root is not mujoco", "<robot/>", Expect::Err(&["<robot>", "mujoco"])));
    v
}

/// Runs `check` on every case under `catch_unwind`; returns the failures (a
/// panic, or an outcome other than expected), each naming the case.
pub fn run<F>(cases: &[Case], check: F) -> Vec<String>
where
    F: Fn(&str) -> Result<(), String>,
{
    // A case's panic is reported with the case's name below; the default hook
    // (kept for panics outside cases) would print each one's backtrace.
    thread_local!(static IN_CASE: std::cell::Cell<bool> = const { std::cell::Cell::new(false) });
    static QUIET: std::sync::Once = std::sync::Once::new();
    QUIET.call_once(|| {
        let default = std::panic::take_hook();
        std::panic::set_hook(Box::new(move |info| {
            if !IN_CASE.with(|c| c.get()) {
                default(info);
            }
        }));
    });
    let mut failures = Vec::new();
    for c in cases {
        IN_CASE.with(|f| f.set(true));
        let outcome = catch_unwind(AssertUnwindSafe(|| check(&c.text)));
        IN_CASE.with(|f| f.set(false));
        match outcome {
            Err(p) => {
                let msg =
                    p.downcast_ref::<String>().cloned().or_else(|| p.downcast_ref::<&str>().map(|s| s.to_string())).unwrap_or_default();
                failures.push(format!("{}: PANIC {msg}", c.name));
            }
            Ok(outcome) => {
                let problem = match (c.expect, &outcome) {
                    (_, Err(m)) if m.trim().is_empty() => Some("an error with an empty message".to_string()),
                    (_, Err(m)) if m.len() > 4096 => Some(format!("an error message of {} bytes", m.len())),
                    (Expect::Ok, Err(m)) => Some(format!("expected Ok, got: {m}")),
                    (Expect::Err(_), Ok(())) => Some("expected an error, got Ok".to_string()),
                    (Expect::Err(words), Err(m)) => words.iter().find(|w| !m.contains(*w)).map(|w| format!("message lacks {w:?}: {m}")),
                    (Expect::ErrAttr, Ok(())) => Some("expected an error, got Ok".to_string()),
                    (Expect::ErrAttr, Err(m)) => {
                        (!m.contains(&format!("'{}'", c.attr))).then(|| format!("message does not name '{}': {m}", c.attr))
                    }
                    _ => None,
                };
                if let Some(p) = problem {
                    failures.push(format!("{}: {p}", c.name));
                }
            }
        }
    }
    failures
}
