//! The FMI schema's attributes and elements that `fmi-schema` does not know, taken out of
//! `modelDescription.xml` before it is parsed.
//!
//! `fmi-schema` reads the variables strictly: an attribute or child element its types do
//! not declare fails the whole file, although the FMI schema allows it. The adapter uses
//! none of these, so they are removed from the text (with the exact span of each, the rest
//! of the file is kept byte for byte):
//!
//! - FMI 3.0 `Float32`/`Float64`: `quantity`, `unit`, `displayUnit`, `relativeQuantity`,
//!   `unbounded`, `nominal`;
//! - FMI 3.0 `Clock`: `intermediateUpdate`, `previous`;
//! - FMI 3.0 `Enumeration` variables, which `fmi-schema` does not have, are read as `Int64`
//!   (whose attributes are a superset of theirs) and reported as `Enumeration`;
//! - FMI 3.0 `Annotations`, wherever they are (their `Annotation`s may hold any XML,
//!   `fmi-schema` takes only text);
//! - FMI 3.0 `BaseUnit`: `A` and `K` (`fmi-schema` knows them as `a` and `k`);
//! - FMI 2.0 `ScalarVariable`: `canHandleMultipleSetPerTimeInstant` and the `Annotations`
//!   child.
//!
//! Anything outside the schema still fails, with `fmi-schema`'s message.

use crate::describe::Version;

/// One change: in element `element` whose parent is `parent` (`*`: any).
enum Rule {
    /// Removes the attribute.
    DropAttr(&'static str, &'static str, &'static str),
    /// Removes the element with everything in it.
    DropElement(&'static str, &'static str),
    /// Renames the element (start and end tag), remembering each one's `name` attribute.
    Rename(&'static str, &'static str, &'static str),
}

const REAL3: &[&str] = &[
    "quantity",
    "unit",
    "displayUnit",
    "relativeQuantity",
    "unbounded",
    "nominal",
];

fn rules(version: Version) -> Vec<Rule> {
    let mut r = Vec::new();
    match version {
        Version::Fmi3 => {
            for ty in ["Float32", "Float64"] {
                for a in REAL3 {
                    r.push(Rule::DropAttr("ModelVariables", ty, a));
                }
            }
            for a in ["intermediateUpdate", "previous"] {
                r.push(Rule::DropAttr("ModelVariables", "Clock", a));
            }
            r.push(Rule::Rename("ModelVariables", "Enumeration", "Int64"));
            r.push(Rule::DropElement("*", "Annotations"));
            // fmi-schema spells the ampere and kelvin exponents `a` and `k`.
            for a in ["A", "K"] {
                r.push(Rule::DropAttr("Unit", "BaseUnit", a));
            }
        }
        Version::Fmi2 => {
            r.push(Rule::DropAttr(
                "ModelVariables",
                "ScalarVariable",
                "canHandleMultipleSetPerTimeInstant",
            ));
            r.push(Rule::DropElement("ScalarVariable", "Annotations"));
        }
    }
    r
}

/// The description ready for `fmi-schema`.
#[derive(Debug, PartialEq)]
pub struct Prepared {
    /// The text without what `fmi-schema` does not know.
    pub xml: String,
    /// The names of the variables read under another element name (FMI 3 `Enumeration`).
    pub renamed: Vec<(String, &'static str)>,
}

/// Takes out of `xml` the schema's attributes and elements that `fmi-schema` refuses (see
/// the module's documentation). Malformed XML is left to `fmi-schema` to report.
pub fn prepare(xml: &str, version: Version) -> Prepared {
    let rules = rules(version);
    // Byte ranges to cut, and (range, replacement) to substitute; in text order.
    let mut edits: Vec<(std::ops::Range<usize>, &'static str)> = Vec::new();
    let mut renamed = Vec::new();
    let mut stack: Vec<&str> = Vec::new();
    // Set inside an element being removed: the depth of its start and where it began.
    let mut dropping: Option<(usize, usize)> = None;
    // The rename of the element whose start tag is being read, and its original name.
    let mut renaming: Option<(&'static str, &'static str)> = None;
    let mut current = "";
    let mut parent = "";
    for token in xmlparser::Tokenizer::from(xml) {
        let Ok(token) = token else {
            return Prepared {
                xml: xml.to_string(),
                renamed: Vec::new(),
            };
        };
        match token {
            xmlparser::Token::ElementStart { local, span, .. } => {
                current = local.as_str();
                parent = stack.last().copied().unwrap_or("");
                stack.push(current);
                renaming = None;
                if dropping.is_some() {
                    continue;
                }
                for rule in &rules {
                    match *rule {
                        Rule::DropElement(p, e) if (p == "*" || p == parent) && e == current => {
                            dropping = Some((stack.len(), span.start()));
                        }
                        Rule::Rename(p, from, to) if p == parent && from == current => {
                            edits.push((local.range(), to));
                            renaming = Some((to, from));
                        }
                        _ => {}
                    }
                }
            }
            xmlparser::Token::Attribute {
                local, value, span, ..
            } => {
                if dropping.is_some() {
                    continue;
                }
                let name = local.as_str();
                let drop = rules.iter().any(|r| {
                    matches!(*r, Rule::DropAttr(p, e, a)
                        if p == parent && e == current && a == name)
                });
                if drop {
                    edits.push((span.range(), ""));
                }
                if let (Some((_, from)), "name") = (renaming, name) {
                    renamed.push((value.as_str().to_string(), from));
                }
            }
            xmlparser::Token::ElementEnd { end, span } => {
                let closes = match end {
                    xmlparser::ElementEnd::Open => false,
                    xmlparser::ElementEnd::Empty | xmlparser::ElementEnd::Close(..) => true,
                };
                if let xmlparser::ElementEnd::Close(_, local) = end {
                    if dropping.is_none() {
                        let p = stack
                            .get(stack.len().wrapping_sub(2))
                            .copied()
                            .unwrap_or("");
                        for rule in &rules {
                            if let Rule::Rename(rp, from, to) = *rule {
                                if rp == p && from == local.as_str() {
                                    edits.push((local.range(), to));
                                }
                            }
                        }
                    }
                }
                if closes {
                    if let Some((depth, begin)) = dropping {
                        if stack.len() == depth {
                            edits.push((begin..span.end(), ""));
                            dropping = None;
                        }
                    }
                    stack.pop();
                }
                renaming = None;
            }
            _ => {}
        }
    }
    let mut out = String::with_capacity(xml.len());
    let mut at = 0;
    for (range, with) in edits {
        out.push_str(&xml[at..range.start]);
        out.push_str(with);
        at = range.end;
    }
    out.push_str(&xml[at..]);
    Prepared { xml: out, renamed }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fmi3_real_attributes_go_and_enumerations_become_int64() {
        let xml = r#"<m><ModelVariables>
<Float64 name="x" valueReference="1" unit="m" nominal="1e-4" start="1"><Alias name="y" displayUnit="mm"/></Float64>
<Enumeration name="e" valueReference="2" declaredType="E" start="1"></Enumeration>
<Clock name="c" valueReference="3" previous="4"/>
<Int8 name="i" valueReference="5"><Annotations><Annotation type="t"><any a="1"><b/></any></Annotation></Annotations></Int8>
</ModelVariables><TypeDefinitions><Float64Type name="T" unit="m"/></TypeDefinitions></m>"#;
        let p = prepare(xml, Version::Fmi3);
        assert_eq!(
            p.xml,
            r#"<m><ModelVariables>
<Float64 name="x" valueReference="1"   start="1"><Alias name="y" displayUnit="mm"/></Float64>
<Int64 name="e" valueReference="2" declaredType="E" start="1"></Int64>
<Clock name="c" valueReference="3" />
<Int8 name="i" valueReference="5"></Int8>
</ModelVariables><TypeDefinitions><Float64Type name="T" unit="m"/></TypeDefinitions></m>"#
        );
        assert_eq!(p.renamed, vec![("e".to_string(), "Enumeration")]);
    }

    #[test]
    fn fmi2_annotations_of_a_variable_are_removed_whole() {
        let xml = r#"<m><ModelVariables><ScalarVariable name="x" canHandleMultipleSetPerTimeInstant="true"><Real/><Annotations><Tool name="t"><a b="1"/></Tool></Annotations></ScalarVariable></ModelVariables></m>"#;
        let p = prepare(xml, Version::Fmi2);
        assert_eq!(
            p.xml,
            r#"<m><ModelVariables><ScalarVariable name="x" ><Real/></ScalarVariable></ModelVariables></m>"#
        );
    }

    #[test]
    fn malformed_text_is_left_as_it_is() {
        let xml = "<m><Float64 unit=\"m\"";
        assert_eq!(prepare(xml, Version::Fmi3).xml, xml);
    }
}
