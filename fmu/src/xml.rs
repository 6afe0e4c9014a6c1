//! Writes `modelDescription.xml` from a [`ModelSpec`]: the only place the XML is produced.

use crate::spec::{Causality, ModelSpec, Start, LOG_CATEGORIES, UNITS};
use std::fmt::Write;

/// Escapes text for an XML attribute value.
pub fn escape(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for ch in s.chars() {
        match ch {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&apos;"),
            c => out.push(c),
        }
    }
    out
}

fn start_attr(start: &Start) -> Option<String> {
    match start {
        Start::Real(v) => v.map(|v| format!("{v:?}")),
        Start::Integer(v) => v.map(|v| v.to_string()),
        Start::Boolean(v) => v.map(|v| v.to_string()),
        Start::String(v) => v.as_ref().map(|v| escape(v)),
    }
}

/// A `dependencies` attribute's value: the variables' indices (value reference + 1), ascending,
/// separated by single spaces.
fn indices(vrs: &[u32]) -> String {
    let mut sorted = vrs.to_vec();
    sorted.sort_unstable();
    let text: Vec<String> = sorted.iter().map(|vr| (vr + 1).to_string()).collect();
    text.join(" ")
}

/// The model description of `spec`, for the generation tool `tool`.
pub fn model_description(spec: &ModelSpec, tool: &str) -> String {
    let mut x = String::new();
    // Writing to a String cannot fail.
    let _ = write!(
        x,
        r#"<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="{id}" guid="{guid}" description="{desc}" generationTool="{tool}" variableNamingConvention="structured" numberOfEventIndicators="0">
  <CoSimulation modelIdentifier="{id}" canHandleVariableCommunicationStepSize="true" canGetAndSetFMUstate="true" canSerializeFMUstate="true" canNotUseMemoryManagementFunctions="true" providesDirectionalDerivative="false"/>
  <UnitDefinitions>
"#,
        id = spec.model_identifier,
        guid = spec.guid,
        desc = escape(spec.description),
        tool = escape(tool),
    );
    for (name, m, s, rad) in UNITS {
        let mut base = String::new();
        for (k, e) in [("m", m), ("s", s), ("rad", rad)] {
            if e != 0 {
                let _ = write!(base, " {k}=\"{e}\"");
            }
        }
        let _ = writeln!(
            x,
            "    <Unit name=\"{}\"><BaseUnit{base}/></Unit>",
            escape(name)
        );
    }
    x.push_str("  </UnitDefinitions>\n  <LogCategories>\n");
    for (name, d) in LOG_CATEGORIES {
        let _ = writeln!(
            x,
            "    <Category name=\"{name}\" description=\"{}\"/>",
            escape(d)
        );
    }
    let _ = write!(
        x,
        "  </LogCategories>\n  <DefaultExperiment startTime=\"0.0\" stopTime=\"{:?}\" stepSize=\"{:?}\"/>\n  <ModelVariables>\n",
        spec.stop_time, spec.step_size
    );
    for v in &spec.vars {
        let _ = writeln!(x, "    <!-- index {} -->", v.vr + 1);
        let initial = match (v.causality, &v.start) {
            (Causality::Output, s) if start_attr(s).is_none() => " initial=\"calculated\"",
            (Causality::Output, _) => " initial=\"exact\"",
            _ => "",
        };
        let _ = writeln!(
            x,
            "    <ScalarVariable name=\"{}\" valueReference=\"{}\" causality=\"{}\" variability=\"{}\"{initial} description=\"{}\">",
            escape(&v.name),
            v.vr,
            v.causality.as_str(),
            v.variability(),
            escape(&v.description)
        );
        let mut attrs = String::new();
        if let Some(u) = v.unit {
            let _ = write!(attrs, " unit=\"{}\"", escape(u));
        }
        if let Some(s) = start_attr(&v.start) {
            let _ = write!(attrs, " start=\"{s}\"");
        }
        let _ = writeln!(x, "      <{}{attrs}/>", v.ty().as_str());
        x.push_str("    </ScalarVariable>\n");
    }
    x.push_str("  </ModelVariables>\n  <ModelStructure>\n    <Outputs>\n");
    let outputs: Vec<_> = spec
        .vars
        .iter()
        .filter(|v| v.causality == Causality::Output)
        .collect();
    // Without a `dependencies` attribute an importer must assume that an unknown depends on
    // every known, inputs included: a closed loop would look like an algebraic loop.
    let deps = indices(&spec.output_dependencies());
    for v in &outputs {
        let _ = writeln!(
            x,
            "      <Unknown index=\"{}\" dependencies=\"{deps}\"/>",
            v.vr + 1
        );
    }
    x.push_str("    </Outputs>\n");
    let calculated: Vec<_> = outputs
        .iter()
        .filter(|v| start_attr(&v.start).is_none())
        .collect();
    if !calculated.is_empty() {
        let deps = indices(&spec.initial_dependencies());
        x.push_str("    <InitialUnknowns>\n");
        for v in calculated {
            let _ = writeln!(
                x,
                "      <Unknown index=\"{}\" dependencies=\"{deps}\"/>",
                v.vr + 1
            );
        }
        x.push_str("    </InitialUnknowns>\n");
    }
    x.push_str("  </ModelStructure>\n</fmiModelDescription>\n");
    x
}

#[cfg(test)]
mod tests {
    use super::*;
    use models::config::Config;

    #[test]
    fn every_variable_appears_once_with_its_reference() {
        let spec = ModelSpec::navigator(&Config::default());
        let xml = model_description(&spec, "test");
        for v in &spec.vars {
            let needle = format!("name=\"{}\" valueReference=\"{}\"", v.name, v.vr);
            assert_eq!(xml.matches(&needle).count(), 1, "{needle}");
        }
        assert!(xml.contains(&spec.guid));
    }

    #[test]
    fn escapes_attribute_text() {
        assert_eq!(escape("a<b & \"c\""), "a&lt;b &amp; &quot;c&quot;");
    }
}
