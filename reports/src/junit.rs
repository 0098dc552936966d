//! The conformance report as JUnit XML, the test-result format CI systems read (GitHub Actions'
//! test reporters, GitLab's `artifacts:reports:junit`, Jenkins).
//!
//! One `<testsuite>` per device × dtype, named `qcreep.conformance.<device>.<dtype>`; one
//! `<testcase>` per check in it (`classname` the suite, `name` the check). A failed check carries
//! `<failure>` whose message names the error, the tolerance and the margin, and whose text is
//! the check's detail; a passed one carries the same numbers in `<system-out>`. A device that was
//! asked for but is absent is a suite of its own with one `<testcase name="device present">` in
//! `<error>`, so a CI view shows it as broken rather than as missing rows. The report's revision,
//! seed and cases are `<properties>` of every suite. The schema this follows is
//! `docs/schemas/junit.xsd`; `cli/tests/formats.rs` validates against it with `xmllint`.
use crate::{CheckResult, ConformanceReport};
use std::fmt::Write;

/// XML-escape text for attributes and element content.
fn esc(s: &str) -> String {
    let mut o = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => o.push_str("&amp;"),
            '<' => o.push_str("&lt;"),
            '>' => o.push_str("&gt;"),
            '"' => o.push_str("&quot;"),
            '\'' => o.push_str("&apos;"),
            // XML 1.0 allows no other control characters.
            c if (c as u32) < 0x20 && !matches!(c, '\t' | '\n' | '\r') => o.push(' '),
            c => o.push(c),
        }
    }
    o
}

fn numbers(r: &CheckResult) -> String {
    let margin = r.margin.map(|m| format!("{m:.3}×")).unwrap_or_else(|| "∞ (error 0)".into());
    format!(
        "max abs err {:.3e}, max rel err {:.3e}; tolerance rel {:.1e} abs {:.1e}; margin {margin}; {} cases",
        r.max_abs_err, r.max_rel_err, r.tolerance.rel, r.tolerance.abs, r.cases
    )
}

fn properties(rep: &ConformanceReport) -> String {
    format!(
        "    <properties>\n      <property name=\"revision\" value=\"{}\"/>\n      <property name=\"seed\" value=\"{}\"/>\n      <property name=\"cases\" value=\"{}\"/>\n    </properties>\n",
        esc(&rep.revision),
        rep.seed,
        rep.cases
    )
}

impl ConformanceReport {
    /// The report as a JUnit XML document.
    pub fn junit(&self) -> String {
        let mut suites: Vec<(String, Vec<&CheckResult>)> = Vec::new();
        for r in &self.results {
            let name = format!("qcreep.conformance.{}.{}", r.device, r.dtype);
            match suites.iter_mut().find(|(n, _)| *n == name) {
                Some((_, v)) => v.push(r),
                None => suites.push((name, vec![r])),
            }
        }
        let failures = self.results.iter().filter(|r| !r.passed).count();
        let tests = self.results.len() + self.missing_devices.len();
        let mut x = String::from("<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n");
        let _ = writeln!(x, "<testsuites name=\"qcreep conform\" tests=\"{tests}\" failures=\"{failures}\" errors=\"{}\">", self.missing_devices.len());
        for (i, (name, rows)) in suites.iter().enumerate() {
            let f = rows.iter().filter(|r| !r.passed).count();
            let _ = writeln!(x, "  <testsuite name=\"{}\" id=\"{i}\" tests=\"{}\" failures=\"{f}\" errors=\"0\" skipped=\"0\">", esc(name), rows.len());
            x.push_str(&properties(self));
            for r in rows {
                let _ = write!(x, "    <testcase classname=\"{}\" name=\"{}\">", esc(name), esc(&r.check));
                if r.passed {
                    let _ = writeln!(x, "<system-out>{}</system-out></testcase>", esc(&format!("{}\n{}", numbers(r), r.detail)));
                } else {
                    let _ = writeln!(x, "\n      <failure message=\"{}\" type=\"tolerance\">{}</failure>\n    </testcase>", esc(&numbers(r)), esc(&format!("{}\ntolerance: {}", r.detail, r.tolerance.reason)));
                }
            }
            x.push_str("  </testsuite>\n");
        }
        for (j, m) in self.missing_devices.iter().enumerate() {
            let name = format!("qcreep.conformance.{}", m.device);
            let _ = writeln!(x, "  <testsuite name=\"{}\" id=\"{}\" tests=\"1\" failures=\"0\" errors=\"1\" skipped=\"0\">", esc(&name), suites.len() + j);
            x.push_str(&properties(self));
            let _ = writeln!(x, "    <testcase classname=\"{}\" name=\"device present\">\n      <error message=\"{}\" type=\"missing-device\"/>\n    </testcase>", esc(&name), esc(&format!("device {} was asked for but is absent: {}", m.device, m.reason)));
            x.push_str("  </testsuite>\n");
        }
        x.push_str("</testsuites>\n");
        x
    }
}

#[cfg(test)]
mod tests {
    use crate::{CheckResult, ConformanceReport, MissingDevice, ToleranceJson};

    fn report() -> ConformanceReport {
        let row = |check: &str, device: &str, passed: bool| CheckResult {
            check: check.into(),
            family: "expm".into(),
            device: device.into(),
            dtype: "f32".into(),
            cases: 2,
            max_abs_err: if passed { 1e-7 } else { 3e-3 },
            max_rel_err: if passed { 2e-7 } else { 4e-3 },
            tolerance: ToleranceJson { rel: 1e-5, abs: 1e-6, reason: "f32 <Padé> & \"squaring\"".into() },
            margin: Some(if passed { 50.0 } else { 0.0025 }),
            passed,
            detail: "‖U†U − I‖_F named".into(),
        };
        ConformanceReport {
            schema: crate::CONFORMANCE_SCHEMA.into(),
            revision: "abc".into(),
            devices: vec!["flex".into(), "wgpu".into()],
            dtypes: vec!["f32".into()],
            seed: 1701,
            cases: 2,
            missing_devices: vec![MissingDevice { device: "cuda".into(), reason: "no GPU".into() }],
            results: vec![row("expm.a", "flex", true), row("expm.b", "flex", false), row("expm.a", "wgpu", true)],
        }
    }

    #[test]
    fn one_testcase_per_row_failures_carry_the_numbers_and_text_is_escaped() {
        let x = report().junit();
        assert_eq!(x.matches("<testcase ").count(), 4, "three rows and the missing device:\n{x}");
        assert!(x.contains("<testsuites name=\"qcreep conform\" tests=\"4\" failures=\"1\" errors=\"1\">"), "{x}");
        assert!(x.contains("<testsuite name=\"qcreep.conformance.flex.f32\" id=\"0\" tests=\"2\" failures=\"1\""), "{x}");
        assert!(x.contains("<failure message=\"max abs err 3.000e-3, max rel err 4.000e-3; tolerance rel 1.0e-5 abs 1.0e-6; margin 0.003×; 2 cases\" type=\"tolerance\">"), "{x}");
        assert!(x.contains("f32 &lt;Padé&gt; &amp; &quot;squaring&quot;"), "{x}");
        assert!(x.contains("<error message=\"device cuda was asked for but is absent: no GPU\" type=\"missing-device\"/>"), "{x}");
    }
}
