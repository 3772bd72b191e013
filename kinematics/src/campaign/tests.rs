//! The campaign reader and writer against hand-made files.

use super::*;

const EXAMPLE: &str = "\
arm,pose,cycle,role,phi0_deg,phi1_deg,phi4_deg,x_mm,y_mm,z_mm,t_s
1,P01,1,identification,-40.000000,130.000000,35.000000,226.8093,-187.9482,627.9810,12.0
1,R1,1,reference,0.000000,107.505466,15.881689,503.8688,1.5751,501.8868,3600.0
";

const HEADER: &str = "arm,pose,cycle,role,phi0_deg,phi1_deg,phi4_deg,x_mm,y_mm,z_mm";

/// A file with HEADER and the given data lines (header is line 1).
fn file(rows: &[&str]) -> String {
    let mut text = format!("{HEADER}\n");
    for row in rows {
        text.push_str(row);
        text.push('\n');
    }
    text
}

const GOOD: &str = "1,P01,1,identification,-40,130,35,226.8,-187.9,627.9";

fn errors_of(text: &str) -> Vec<CsvError> {
    match parse_campaign(text) {
        Ok(c) => panic!("expected errors, parsed {c:?}"),
        Err(e) => e,
    }
}

/// The error at `line` about `column`; fails the test when there is none.
fn find<'a>(errors: &'a [CsvError], line: usize, column: Option<&str>) -> &'a CsvError {
    errors
        .iter()
        .find(|e| e.line == line && e.column.as_deref() == column)
        .unwrap_or_else(|| panic!("no error at line {line}, column {column:?}: {errors:#?}"))
}

fn single(text: &str, line: usize, column: Option<&str>) -> CsvError {
    let errors = errors_of(text);
    assert_eq!(errors.len(), 1, "{errors:#?}");
    find(&errors, line, column).clone()
}

#[test]
fn data_md_example_parses() {
    let c = parse_campaign(EXAMPLE).expect("example parses");
    assert_eq!(c.layout, JointLayout::Paragrip);
    assert_eq!(c.rows.len(), 2);
    assert!(c.extra_columns.is_empty());
    let r = &c.rows[0];
    assert_eq!(r.line, 2);
    assert_eq!((r.arm.as_str(), r.pose.as_str(), r.cycle), ("1", "P01", 1));
    assert_eq!(r.role, Role::Identification);
    assert_eq!(r.joints_deg, vec![-40.0, 130.0, 35.0]);
    assert_eq!(r.position_mm, [226.8093, -187.9482, 627.9810]);
    assert_eq!(r.t_s, Some(12.0));
    assert_eq!(r.dir, vec![None, None, None]);
    assert_eq!(r.orientation_deg, None);
    assert_eq!(c.rows[1].role, Role::Reference);
    assert_eq!(c.rows[1].line, 3);
    assert_eq!(c.arms(), vec!["1".to_string()]);
    assert_eq!(
        c.joint_column_names(),
        vec!["phi0_deg", "phi1_deg", "phi4_deg"]
    );
}

#[test]
fn bom_crlf_and_quoted_fields_accepted() {
    let text = "\u{feff}arm,\"pose\",role,phi0_deg,phi1_deg,phi4_deg,x_mm,y_mm,z_mm,note\r\n\
                \"1\",\"P,01\",identification,1,2,3,10,20,30,\"said \"\"hi\"\"\"\r\n\
                2, \"P02\" ,reference,1,2,3,10,20,30,\"two\r\nlines\"\r\n\
                2,P03,reference,1,2,3,10,20,30,x\r\n";
    let c = parse_campaign(text).expect("parses");
    assert_eq!(c.columns[0], "arm");
    assert_eq!(c.rows.len(), 3);
    assert_eq!(c.rows[0].pose, "P,01");
    assert_eq!(c.rows[0].extra, vec!["said \"hi\"".to_string()]);
    assert_eq!(c.rows[1].pose, "P02");
    assert_eq!(c.rows[1].extra, vec!["two\r\nlines".to_string()]);
    // The quoted line break spans lines 3 and 4, so the next row is on line 5.
    assert_eq!(c.rows[2].line, 5);
    assert_eq!(c.rows[0].cycle, 1, "cycle defaults to 1");
}

#[test]
fn extra_columns_kept() {
    let text = "operator,arm,pose,role,phi0_deg,phi1_deg,phi4_deg,x_mm,y_mm,z_mm,probe\n\
                ann,1,P01,identification,1,2,3,10,20,30,T1\n";
    let c = parse_campaign(text).expect("parses");
    assert_eq!(c.extra_columns, vec!["operator", "probe"]);
    assert_eq!(c.rows[0].extra, vec!["ann", "T1"]);
}

#[test]
fn round_trip_write_parse() {
    let text = "probe,arm,pose,cycle,role,phi0_deg,phi1_deg,phi4_deg,x_mm,y_mm,z_mm,t_s,\
                payload_kg,dir_phi0,dir_phi1,dir_phi4,temp_c\n\
                \"a,b\",1,P01,1,identification,-40.5,130.125,35,226.8093,-187.9482,627.981,\
                12,0.5,+1,-1,,20.5\n\
                \"q\"\"x\",2,P01,2,reference,0.1,1e-7,-0,1,2,3,,,1,,-1,\n";
    let c = parse_campaign(text).expect("parses");
    let written = write_campaign(&c);
    let back = parse_campaign(&written).expect("written text parses");
    assert_eq!(back, c, "{written}");

    // A campaign built in code: spec columns first, then extras.
    let mut built = c.clone();
    built.columns.clear();
    let written = write_campaign(&built);
    assert!(
        written.starts_with("arm,pose,cycle,role,phi0_deg,"),
        "{written}"
    );
    assert!(written
        .lines()
        .next()
        .is_some_and(|h| h.ends_with(",probe")));
    let back = parse_campaign(&written).expect("parses");
    assert_eq!(back.rows, c.rows);
}

#[test]
fn serial_robot_with_orientation() {
    let text = "arm,pose,role,q1_deg,q2_deg,q3_deg,q4_deg,q5_deg,q6_deg,x_mm,y_mm,z_mm,\
                rx_deg,ry_deg,rz_deg,dir_q2\n\
                ur5,P1,identification,0,-90,90,-90,-90,0,400,-100,300,180,0,90,-1\n\
                ur5,P2,reference,10,-80,70,-80,-90,5,380,-90,320,,,,\n";
    let c = parse_campaign(text).expect("parses");
    assert_eq!(c.layout, JointLayout::Serial { joints: 6 });
    assert_eq!(c.joint_column_names()[5], "q6_deg");
    assert_eq!(
        c.rows[0].joints_deg,
        vec![0.0, -90.0, 90.0, -90.0, -90.0, 0.0]
    );
    assert_eq!(c.rows[0].orientation_deg, Some([180.0, 0.0, 90.0]));
    assert_eq!(c.rows[1].orientation_deg, None);
    assert_eq!(c.rows[0].dir, vec![None, Some(-1), None, None, None, None]);
    let back = parse_campaign(&write_campaign(&c)).expect("round trip");
    assert_eq!(back, c);
}

#[test]
fn several_bad_rows_give_several_errors() {
    let text = file(&[
        GOOD,
        "1,P02,1,identification,-40,400,35,226.8,-187.9,627.9",
        "1,P03,1,ident,-40,130,35,226.8,-187.9,627.9",
        "1,P04,0,identification,abc,130,35,226.8,-187.9,627.9",
    ]);
    let errors = errors_of(&text);
    assert_eq!(errors.len(), 4, "{errors:#?}");
    find(&errors, 3, Some("phi1_deg"));
    find(&errors, 4, Some("role"));
    find(&errors, 5, Some("cycle"));
    find(&errors, 5, Some("phi0_deg"));
}

#[test]
fn missing_required_columns_one_error_each() {
    let text = "arm,phi0_deg,phi1_deg,phi4_deg,x_mm,z_mm\n1,1,2,3,4,5\n";
    let errors = errors_of(text);
    assert_eq!(errors.len(), 3, "{errors:#?}");
    for column in ["pose", "role", "y_mm"] {
        let e = find(&errors, 1, Some(column));
        assert_eq!(e.message, "missing required column");
    }
}

#[test]
fn header_names_matched_exactly_with_hint() {
    let text = "ARM,pose,role,phi0_deg,phi1_deg,phi4_deg,x_mm,y_mm,z_mm\n\
                1,P,reference,1,2,3,4,5,6\n";
    let e = single(text, 1, Some("arm"));
    assert!(e.message.contains("lower case"), "{}", e.message);
    // Surrounding whitespace of header cells is trimmed.
    let text = " arm , pose,role,phi0_deg,phi1_deg,phi4_deg,x_mm,y_mm,z_mm\n\
                1,P,reference,1,2,3,4,5,6\n";
    assert!(parse_campaign(text).is_ok());
}

#[test]
fn duplicate_header_name() {
    let text = format!("{HEADER},x_mm\n{GOOD},1\n");
    let e = single(&text, 1, Some("x_mm"));
    assert!(e.message.contains("duplicate"), "{}", e.message);
}

#[test]
fn empty_header_name() {
    let text = format!("{HEADER},\n{GOOD},\n");
    let e = single(&text, 1, None);
    assert!(e.message.contains("column 11"), "{}", e.message);
}

#[test]
fn paragrip_needs_all_three_joints() {
    let text = "arm,pose,role,phi0_deg,x_mm,y_mm,z_mm\n1,P,reference,1,4,5,6\n";
    let errors = errors_of(text);
    assert_eq!(errors.len(), 2, "{errors:#?}");
    find(&errors, 1, Some("phi1_deg"));
    find(&errors, 1, Some("phi4_deg"));
}

#[test]
fn serial_needs_every_joint_up_to_the_highest() {
    let text = "arm,pose,role,q1_deg,q2_deg,q4_deg,x_mm,y_mm,z_mm\n\
                1,P,reference,1,2,4,4,5,6\n";
    let e = single(text, 1, Some("q3_deg"));
    assert_eq!(e.message, "missing required column");
}

#[test]
fn no_joint_columns_names_the_phi_columns() {
    let text = "arm,pose,role,x_mm,y_mm,z_mm\n1,P,reference,4,5,6\n";
    let errors = errors_of(text);
    assert_eq!(errors.len(), 3, "{errors:#?}");
    for column in PARAGRIP_JOINTS {
        find(&errors, 1, Some(column));
    }
}

#[test]
fn both_joint_kinds_rejected() {
    let text = format!("{HEADER},q1_deg\n{GOOD},5\n");
    let e = single(&text, 1, Some("q1_deg"));
    assert!(e.message.contains("both"), "{}", e.message);
}

#[test]
fn badly_numbered_joint_column() {
    let text = "arm,pose,role,q0_deg,q1_deg,x_mm,y_mm,z_mm\n1,P,reference,1,2,4,5,6\n";
    single(text, 1, Some("q0_deg"));
    let text = "arm,pose,role,q01_deg,q1_deg,x_mm,y_mm,z_mm\n1,P,reference,1,2,4,5,6\n";
    single(text, 1, Some("q01_deg"));
    let text = "arm,pose,role,q1_deg,q99999999999999999999999_deg,x_mm,y_mm,z_mm\n\
                1,P,reference,1,2,4,5,6\n";
    single(text, 1, Some("q99999999999999999999999_deg"));
}

#[test]
fn columns_of_the_other_kind_rejected() {
    let text = format!("{HEADER},rx_deg,dir_q1\n{GOOD},1,1\n");
    let errors = errors_of(&text);
    assert_eq!(errors.len(), 2, "{errors:#?}");
    find(&errors, 1, Some("rx_deg"));
    find(&errors, 1, Some("dir_q1"));

    let text = "arm,pose,role,q1_deg,q2_deg,x_mm,y_mm,z_mm,dir_phi0,dir_q3\n\
                1,P,reference,1,2,4,5,6,1,1\n";
    let errors = errors_of(text);
    assert_eq!(errors.len(), 2, "{errors:#?}");
    find(&errors, 1, Some("dir_phi0"));
    find(&errors, 1, Some("dir_q3"));
}

#[test]
fn orientation_all_three_or_none() {
    let text = "arm,pose,role,q1_deg,x_mm,y_mm,z_mm,rx_deg,ry_deg\n\
                1,P,reference,1,4,5,6,1,2\n";
    single(text, 1, Some("rz_deg"));
    let text = "arm,pose,role,q1_deg,x_mm,y_mm,z_mm,rx_deg,ry_deg,rz_deg\n\
                1,P,reference,1,4,5,6,1,,3\n";
    single(text, 2, Some("ry_deg"));
    let text = "arm,pose,role,q1_deg,x_mm,y_mm,z_mm,rx_deg,ry_deg,rz_deg\n\
                1,P,reference,1,4,5,6,1,2,361\n";
    single(text, 2, Some("rz_deg"));
}

#[test]
fn numbers_must_be_finite() {
    for bad in ["NaN", "inf", "-infinity", "abc", "1.2.3", "1,5", ""] {
        let row = format!("1,P01,1,identification,-40,130,35,\"{bad}\",-187.9,627.9");
        let e = single(&file(&[&row]), 2, Some("x_mm"));
        assert!(!e.message.is_empty());
    }
    let row = "1,P01,1,identification,-40,130,35,\"1,5\",-187.9,627.9";
    let e = single(&file(&[row]), 2, Some("x_mm"));
    assert!(e.message.contains("decimal separator"), "{}", e.message);
    let row = "1,P01,1,identification,-40,,35,1,2,3";
    let e = single(&file(&[row]), 2, Some("phi1_deg"));
    assert!(e.message.contains("required"), "{}", e.message);
}

#[test]
fn angles_within_one_turn() {
    let row = "1,P01,1,identification,-40,400,35,226.8,-187.9,627.9";
    let e = single(&file(&[row]), 2, Some("phi1_deg"));
    assert_eq!(
        e.to_string(),
        "line 2, column phi1_deg: angle 400 outside [-360, 360]"
    );
    let row = "1,P01,1,identification,-360.0001,360,-360,226.8,-187.9,627.9";
    single(&file(&[row]), 2, Some("phi0_deg"));
}

#[test]
fn positions_within_5_m() {
    let row = "1,P01,1,identification,-40,130,35,10,6000,1";
    let e = single(&file(&[row]), 2, Some("y_mm"));
    assert!(e.message.contains("y_mm"), "{}", e.message);
    // Each axis within 5 m, the norm beyond: reported on x_mm.
    let row = "1,P01,1,identification,-40,130,35,3000,3000,3000";
    let e = single(&file(&[row]), 2, Some("x_mm"));
    assert!(e.message.contains("5196.2"), "{}", e.message);
    // Exactly 5 m is accepted.
    let row = "1,P01,1,identification,-40,130,35,3000,4000,0";
    assert!(parse_campaign(&file(&[row])).is_ok());
}

#[test]
fn cycle_positive_integer() {
    for bad in ["0", "-1", "1.5", "x", "99999999999"] {
        let row = format!("1,P01,{bad},identification,-40,130,35,226.8,-187.9,627.9");
        single(&file(&[&row]), 2, Some("cycle"));
    }
    let row = "1,P01,,identification,-40,130,35,226.8,-187.9,627.9";
    let c = parse_campaign(&file(&[row])).expect("empty cycle is the default");
    assert_eq!(c.rows[0].cycle, 1);
}

#[test]
fn role_from_its_set() {
    let row = "1,P01,1,Reference,-40,130,35,226.8,-187.9,627.9";
    let e = single(&file(&[row]), 2, Some("role"));
    assert!(e.message.contains("Reference"), "{}", e.message);
    let row = "1,P01,1,,-40,130,35,226.8,-187.9,627.9";
    single(&file(&[row]), 2, Some("role"));
}

#[test]
fn dir_from_its_set() {
    let header = format!("{HEADER},dir_phi0,dir_phi1,dir_phi4");
    let text = format!("{header}\n{GOOD},+1,-1,\n1,P02,1,reference,1,2,3,4,5,6,1,,-1\n");
    let c = parse_campaign(&text).expect("parses");
    assert_eq!(c.rows[0].dir, vec![Some(1), Some(-1), None]);
    assert_eq!(c.rows[1].dir, vec![Some(1), None, Some(-1)]);
    let text = format!("{header}\n{GOOD},0,-1,\n");
    single(&text, 2, Some("dir_phi0"));
    let text = format!("{header}\n{GOOD},1,2,\n");
    single(&text, 2, Some("dir_phi1"));
}

#[test]
fn payload_not_negative() {
    let text = format!("{HEADER},payload_kg\n{GOOD},-0.5\n");
    let e = single(&text, 2, Some("payload_kg"));
    assert!(e.message.contains("negative"), "{}", e.message);
    let text = format!("{HEADER},payload_kg\n{GOOD},inf\n");
    single(&text, 2, Some("payload_kg"));
    // A wrong unit (grams, or a typing error) is not a payload: 10 t is the bound.
    let text = format!("{HEADER},payload_kg\n{GOOD},1e9\n");
    let e = single(&text, 2, Some("payload_kg"));
    assert!(
        e.message.contains("1e9 kg is more than any robot arm"),
        "{}",
        e.message
    );
    let text = format!("{HEADER},payload_kg\n{GOOD},2300\n");
    assert!(parse_campaign(&text).is_ok());
    let text = format!("{HEADER},payload_kg\n{GOOD},0\n");
    assert_eq!(
        parse_campaign(&text).map(|c| c.rows[0].payload_kg),
        Ok(Some(0.0))
    );
}

#[test]
fn t_s_and_temp_c_finite() {
    let text = format!("{HEADER},t_s,temp_c\n{GOOD},nan,20\n");
    single(&text, 2, Some("t_s"));
    let text = format!("{HEADER},t_s,temp_c\n{GOOD},1,-inf\n");
    single(&text, 2, Some("temp_c"));
    let text = format!("{HEADER},t_s,temp_c\n{GOOD},,\n");
    let c = parse_campaign(&text).expect("empty optional cells");
    assert_eq!((c.rows[0].t_s, c.rows[0].temp_c), (None, None));
}

#[test]
fn duplicate_arm_pose_cycle() {
    let text = file(&[
        GOOD,
        "1,P01,2,identification,-40,130,35,226.8,-187.9,627.9",
        "2,P01,1,identification,-40,130,35,226.8,-187.9,627.9",
        "1,P01,1,reference,-40,130,35,226.8,-187.9,627.9",
    ]);
    let e = single(&text, 5, Some("pose"));
    assert!(e.message.contains("line 2"), "{}", e.message);
    // Without a cycle column every row is cycle 1.
    let text = "arm,pose,role,phi0_deg,phi1_deg,phi4_deg,x_mm,y_mm,z_mm\n\
                1,P,reference,1,2,3,4,5,6\n\
                1,P,reference,1,2,3,4,5,6\n";
    single(text, 3, Some("pose"));
}

#[test]
fn empty_file() {
    for text in ["", "  \n\t\r\n", "\u{feff}"] {
        let errors = errors_of(text);
        assert_eq!(
            errors,
            vec![CsvError {
                line: 0,
                column: None,
                message: "empty file".into()
            }]
        );
        assert_eq!(errors[0].to_string(), "empty file");
    }
}

#[test]
fn header_alone() {
    let e = single(&format!("{HEADER}\n\n"), 1, None);
    assert_eq!(e.message, "no data rows");
    let e = single(HEADER, 1, None);
    assert_eq!(e.message, "no data rows");
}

#[test]
fn wrong_delimiter() {
    let text = HEADER.replace(',', ";") + "\n1;P01;1;reference;1;2;3;4;5;6\n";
    let e = single(&text, 1, None);
    assert!(
        e.message.contains("comma") && e.message.contains("';'"),
        "{}",
        e.message
    );
    let text = HEADER.replace(',', "\t") + "\n1\tP01\t1\treference\t1\t2\t3\t4\t5\t6\n";
    let e = single(&text, 1, None);
    assert!(
        e.message.contains("comma") && e.message.contains("tab"),
        "{}",
        e.message
    );
}

#[test]
fn field_count_must_match_header() {
    let text = file(&[GOOD, "1,P02,1,identification,-40,130,35,226.8,-187.9", GOOD]);
    let errors = errors_of(&text);
    assert_eq!(errors.len(), 2, "{errors:#?}");
    let e = find(&errors, 3, None);
    assert!(e.message.contains("9 fields"), "{}", e.message);
    find(&errors, 4, Some("pose")); // GOOD twice: duplicate
    let text = file(&[&format!("{GOOD},extra")]);
    single(&text, 2, None);
}

#[test]
fn blank_lines_skipped_but_counted() {
    let text = format!("\n{HEADER}\n\n   \n{GOOD}\r\n\t\n1,P02,1,reference,1,2,3,4,5,6\n\n");
    let c = parse_campaign(&text).expect("parses");
    let lines: Vec<usize> = c.rows.iter().map(|r| r.line).collect();
    assert_eq!(lines, vec![5, 7]);
    let text = format!("{HEADER}\n\n\n1,P02,1,reference,1,2,3,4,5,6000\n");
    single(&text, 4, Some("z_mm"));
}

#[test]
fn unterminated_quote() {
    let text = file(&[
        GOOD,
        "1,\"P02,1,identification,-40,130,35,226.8,-187.9,627.9",
        GOOD,
    ]);
    let e = single(&text, 3, Some("pose"));
    assert!(e.message.contains("unterminated"), "{}", e.message);
    let text = "arm,\"pose,role\n";
    let e = single(text, 1, None);
    assert!(e.message.contains("unterminated"), "{}", e.message);
}

#[test]
fn text_after_closing_quote() {
    let row = "1,\"P01\"x,1,identification,-40,130,35,226.8,-187.9,627.9";
    let e = single(&file(&[row]), 2, Some("pose"));
    assert!(e.message.contains("closing quote"), "{}", e.message);
}

#[test]
fn arm_and_pose_not_empty() {
    let row = ",P01,1,identification,-40,130,35,226.8,-187.9,627.9";
    single(&file(&[row]), 2, Some("arm"));
    let row = "1,  ,1,identification,-40,130,35,226.8,-187.9,627.9";
    single(&file(&[row]), 2, Some("pose"));
}

#[test]
fn error_list_capped() {
    let rows: Vec<String> = (0..1500)
        .map(|i| format!("1,P{i},1,identification,999,130,35,1,2,3"))
        .collect();
    let refs: Vec<&str> = rows.iter().map(String::as_str).collect();
    let errors = errors_of(&file(&refs));
    assert_eq!(errors.len(), MAX_ERRORS);
    find(&errors, 2, Some("phi0_deg"));
    let last = errors.last().map(|e| e.message.clone()).unwrap_or_default();
    assert!(last.contains("more than"), "{last}");
}

#[test]
fn display_format() {
    let e = CsvError {
        line: 7,
        column: Some("phi1_deg".into()),
        message: "angle 400 outside [-360, 360]".into(),
    };
    assert_eq!(
        e.to_string(),
        "line 7, column phi1_deg: angle 400 outside [-360, 360]"
    );
    let e = CsvError {
        line: 3,
        column: None,
        message: "row has 9 fields but the header has 10".into(),
    };
    assert_eq!(
        e.to_string(),
        "line 3: row has 9 fields but the header has 10"
    );
}

#[test]
fn an_arm_labels_its_setups_all_or_none() {
    let text = "arm,pose,role,phi0_deg,phi1_deg,phi4_deg,x_mm,y_mm,z_mm,setup\n\
                1,P01,identification,1,2,3,10,20,30,A\n\
                1,P02,identification,1,2,3,10,20,30,\n\
                2,P01,identification,1,2,3,10,20,30,\n";
    let e = parse_campaign(text).unwrap_err();
    assert_eq!(e.len(), 1, "{e:?}");
    assert_eq!(
        e[0].to_string(),
        "line 3, column setup: arm \"1\": no setup label, while line 2 labels setup \"A\"; \
         label every row's setup or none"
    );
}

#[test]
fn line_ends_of_cr_alone_are_named() {
    let text = format!("{HEADER}\r{GOOD}\r");
    let e = parse_campaign(&text).unwrap_err();
    assert_eq!(e.len(), 1, "{e:?}");
    assert!(e[0].to_string().contains("CR alone"), "{}", e[0]);
}

#[test]
fn odd_input_does_not_panic() {
    let long = "é".repeat(100);
    let inputs = [
        "\"".to_string(),
        "\"\"\"".to_string(),
        ",,,\n,,,".to_string(),
        "\r".to_string(),
        "\r\r\n\r".to_string(),
        format!("{HEADER}\n{long},P,1,reference,1,2,3,4,5,{long}\n"),
        format!("{HEADER}\n\"{long}"),
        "日本,語\n1,2\n".to_string(),
        "q1_deg\n1\n".to_string(),
        "\u{feff}\u{feff}arm\n".to_string(),
    ];
    for text in &inputs {
        let _ = parse_campaign(text);
        let _ = parse_selfcal(text);
    }
    let text = format!("{HEADER}\n1,P,1,reference,1,2,3,4,5,{long}\n");
    let e = single(&text, 2, Some("z_mm"));
    assert!(e.message.contains("..."), "{}", e.message);
}

const SELFCAL: &str = "pose,arm,phi0_deg,phi1_deg,phi4_deg,alpha_r_deg,t_s\n\
                       O1,1,-40,130,35,10.5,1\n\
                       O1,2,40,120,30,-10,\n\
                       O2,1,0,100,20,0,5\n";

#[test]
fn selfcal_parses() {
    let readings = parse_selfcal(SELFCAL).expect("parses");
    assert_eq!(readings.len(), 3);
    assert_eq!(
        readings[0],
        ObjectPoseReading {
            line: 2,
            pose: "O1".into(),
            arm: "1".into(),
            joints_deg: [-40.0, 130.0, 35.0],
            alpha_r_deg: 10.5,
            t_s: Some(1.0),
        }
    );
    assert_eq!(readings[1].t_s, None);
    let no_t = "arm,pose,phi0_deg,phi1_deg,phi4_deg,alpha_r_deg\n1,O1,1,2,3,4\n";
    assert_eq!(parse_selfcal(no_t).map(|r| r.len()), Ok(1));
}

fn selfcal_errors(text: &str) -> Vec<CsvError> {
    match parse_selfcal(text) {
        Ok(r) => panic!("expected errors, parsed {r:?}"),
        Err(e) => e,
    }
}

#[test]
fn selfcal_missing_columns() {
    let errors = selfcal_errors("pose,arm,phi0_deg,phi4_deg\nO1,1,1,2\n");
    assert_eq!(errors.len(), 2, "{errors:#?}");
    find(&errors, 1, Some("phi1_deg"));
    find(&errors, 1, Some("alpha_r_deg"));
}

#[test]
fn selfcal_duplicate_pose_arm() {
    let text = format!("{SELFCAL}O1,2,1,2,3,4,5\n");
    let errors = selfcal_errors(&text);
    assert_eq!(errors.len(), 1, "{errors:#?}");
    let e = find(&errors, 5, Some("arm"));
    assert!(e.message.contains("line 3"), "{}", e.message);
}

#[test]
fn selfcal_values_checked() {
    let text = format!("{SELFCAL}O3,1,1,2,3,361,x\nO4,,1,2,3,4,\n");
    let errors = selfcal_errors(&text);
    assert_eq!(errors.len(), 3, "{errors:#?}");
    find(&errors, 5, Some("alpha_r_deg"));
    find(&errors, 5, Some("t_s"));
    find(&errors, 6, Some("arm"));
    let errors = selfcal_errors("");
    find(&errors, 0, None);
    let errors = selfcal_errors("pose;arm\n");
    find(&errors, 1, None);
}

/// One axis' uncertainty alone would be dropped without a word: the file is refused with
/// the columns it lacks.
#[test]
fn an_uncertainty_column_needs_its_two_partners() {
    let text = format!("{HEADER},sx_mm\n{GOOD},0.01\n");
    let errors = errors_of(&text);
    assert_eq!(errors.len(), 2, "{errors:#?}");
    for col in ["sy_mm", "sz_mm"] {
        assert!(find(&errors, 1, Some(col))
            .message
            .contains("sx_mm, sy_mm and sz_mm together"));
    }
    let all = format!("{HEADER},sx_mm,sy_mm,sz_mm\n{GOOD},0.01,0.02,0.03\n");
    assert!(parse_campaign(&all).is_ok());
}
