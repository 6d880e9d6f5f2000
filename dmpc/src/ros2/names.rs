//! ROS 2 names, validated as ROS validates them, before anything is declared.
//!
//! A topic name (ROS 2 design, "Topic and Service name mapping"; `rmw_validate_full_topic_name`)
//! is tokens of `[A-Za-z0-9_]` separated by `/`, no token empty or starting with a digit,
//! no trailing `/`. A name with a leading `/` is absolute; one without is relative and
//! resolves against the node's namespace, which for dmpc's nodes is `/`, so
//! `husky/cmd_vel` and `/husky/cmd_vel` are the same topic. `~` (private names) and `{…}`
//! substitutions are refused: dmpc has nothing to substitute. A node name is one token
//! of `[A-Za-z0-9_]` not starting with a digit (`rmw_validate_node_name`).

/// The longest fully qualified topic name accepted, bytes (well under the 256 that
/// RTPS allows a DDS topic name, `rt/` and all).
pub const MAX_TOPIC_LEN: usize = 200;
/// The longest node name accepted, bytes.
pub const MAX_NODE_NAME_LEN: usize = 64;
/// The largest ROS domain id (DDS maps ids above 232 to ports outside the valid range on
/// Linux; rmw_zenoh puts the id in its keys and accepts the same range by convention).
pub const MAX_DOMAIN_ID: u32 = 232;

/// A name ROS would refuse.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{what} {name:?}: {reason}")]
pub struct NameError {
    /// Which name (the flag or configuration key).
    pub what: String,
    /// The name given.
    pub name: String,
    /// Why it is refused.
    pub reason: &'static str,
}

/// The fully qualified form (leading `/`) of the topic name `name`, or why ROS would
/// refuse it; `what` names the flag or key in the error.
///
/// ```
/// use dmpc::ros2::names::topic;
/// assert_eq!(topic("--cmd-vel", "husky/cmd_vel").unwrap(), "/husky/cmd_vel");
/// assert_eq!(topic("--cmd-vel", "/husky/cmd_vel").unwrap(), "/husky/cmd_vel");
/// assert!(topic("--cmd-vel", "/husky//cmd_vel").is_err());
/// assert!(topic("--cmd-vel", "/2husky/cmd_vel").is_err());
/// ```
///
/// # Errors
/// [`NameError`] naming `what`, the name and the rule it breaks.
pub fn topic(what: &str, name: &str) -> Result<String, NameError> {
    let err = |reason| NameError {
        what: what.to_owned(),
        name: name.to_owned(),
        reason,
    };
    if name.is_empty() || name == "/" {
        return Err(err("is empty"));
    }
    if name.starts_with('~') || name.contains('{') || name.contains('}') {
        return Err(err(
            "private (~) names and {substitutions} are not supported: give the full name",
        ));
    }
    let relative = name.strip_prefix('/').unwrap_or(name);
    if relative.ends_with('/') {
        return Err(err("must not end with '/'"));
    }
    for token in relative.split('/') {
        if token.is_empty() {
            return Err(err("has an empty token ('//')"));
        }
        if !token
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || b == b'_')
        {
            return Err(err("may hold only letters, digits, '_' and '/' separators"));
        }
        if token.as_bytes()[0].is_ascii_digit() {
            return Err(err("a token must not start with a digit"));
        }
    }
    let full = format!("/{relative}");
    if full.len() > MAX_TOPIC_LEN {
        return Err(err("is longer than 200 bytes"));
    }
    Ok(full)
}

/// `name` if it is a valid node name.
///
/// # Errors
/// [`NameError`] naming `what` and the rule.
pub fn node(what: &str, name: &str) -> Result<String, NameError> {
    let err = |reason| NameError {
        what: what.to_owned(),
        name: name.to_owned(),
        reason,
    };
    if name.is_empty() {
        return Err(err("is empty"));
    }
    if name.len() > MAX_NODE_NAME_LEN {
        return Err(err("is longer than 64 bytes"));
    }
    if !name.bytes().all(|b| b.is_ascii_alphanumeric() || b == b'_') {
        return Err(err("may hold only letters, digits and '_'"));
    }
    if name.as_bytes()[0].is_ascii_digit() {
        return Err(err("must not start with a digit"));
    }
    Ok(name.to_owned())
}

/// The ROS domain id: `flag` if given, else the `ROS_DOMAIN_ID` environment variable
/// (`env`, passed in so the caller decides where it comes from), else 0.
///
/// # Errors
/// [`NameError`] for an id above [`MAX_DOMAIN_ID`] or a `ROS_DOMAIN_ID` that is not a
/// number.
pub fn domain_id(flag: Option<u32>, env: Option<&str>) -> Result<u32, NameError> {
    let (what, id) = match (flag, env) {
        (Some(id), _) => ("--ros-domain-id", id),
        (None, Some(text)) if !text.trim().is_empty() => (
            "ROS_DOMAIN_ID",
            text.trim().parse::<u32>().map_err(|_| NameError {
                what: "ROS_DOMAIN_ID".into(),
                name: text.to_owned(),
                reason: "is not a whole number",
            })?,
        ),
        _ => return Ok(0),
    };
    if id > MAX_DOMAIN_ID {
        return Err(NameError {
            what: what.into(),
            name: id.to_string(),
            reason: "is above 232, the largest ROS domain id",
        });
    }
    Ok(id)
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn topic_names_follow_ros() {
        for (name, full) in [
            ("/cf1/pose", "/cf1/pose"),
            ("cmd_vel", "/cmd_vel"),
            ("/a_b/C9/_x", "/a_b/C9/_x"),
        ] {
            assert_eq!(topic("t", name).unwrap(), full, "{name}");
        }
        for (name, why) in [
            ("", "is empty"),
            ("/", "is empty"),
            ("/a/", "must not end with '/'"),
            ("a//b", "has an empty token ('//')"),
            (
                "/a-b",
                "may hold only letters, digits, '_' and '/' separators",
            ),
            ("/a/9b", "a token must not start with a digit"),
            (
                "~/pose",
                "private (~) names and {substitutions} are not supported: give the full name",
            ),
            (
                "/{node}/pose",
                "private (~) names and {substitutions} are not supported: give the full name",
            ),
            (
                "/a b",
                "may hold only letters, digits, '_' and '/' separators",
            ),
            (
                "/ä",
                "may hold only letters, digits, '_' and '/' separators",
            ),
        ] {
            let e = topic("hw.ros2.cmd_vel", name).unwrap_err();
            assert_eq!(e.reason, why, "{name}");
            assert!(e.to_string().starts_with("hw.ros2.cmd_vel"), "{e}");
        }
        assert!(topic("t", &format!("/{}", "a".repeat(200))).is_err());
        assert!(topic("t", &format!("/{}", "a".repeat(199))).is_ok());
    }

    #[test]
    fn node_names_and_domain_ids() {
        assert_eq!(node("n", "dmpc_world").unwrap(), "dmpc_world");
        assert!(node("n", "dmpc-world").is_err());
        assert!(node("n", "1world").is_err());
        assert!(node("n", "").is_err());
        assert_eq!(domain_id(None, None).unwrap(), 0);
        assert_eq!(domain_id(None, Some("42")).unwrap(), 42);
        assert_eq!(domain_id(Some(7), Some("42")).unwrap(), 7);
        assert_eq!(domain_id(None, Some(" ")).unwrap(), 0);
        assert_eq!(
            domain_id(None, Some("x")).unwrap_err().what,
            "ROS_DOMAIN_ID"
        );
        assert_eq!(
            domain_id(Some(233), None).unwrap_err().what,
            "--ros-domain-id"
        );
        assert_eq!(domain_id(Some(232), None).unwrap(), 232);
    }
}
