//! The few protocol-buffer encodings the project writes (TensorBoard events, ONNX models):
//! varints, varint fields and length-delimited fields. Both formats are fixed, small message
//! sets, so a protobuf crate and its code generator would add more than they save.

/// Appends `v` as a base-128 varint.
pub fn varint(mut v: u64, out: &mut Vec<u8>) {
    while v >= 0x80 {
        out.push((v as u8) | 0x80);
        v >>= 7;
    }
    out.push(v as u8);
}

/// Appends field `field` as a varint (wire type 0): integers, enums, booleans.
pub fn int_field(field: u32, v: u64, out: &mut Vec<u8>) {
    varint(u64::from(field << 3), out);
    varint(v, out);
}

/// Appends field `field` as length-delimited bytes (wire type 2): strings, bytes, messages.
pub fn bytes_field(field: u32, bytes: &[u8], out: &mut Vec<u8>) {
    varint(u64::from(field << 3 | 2), out);
    varint(bytes.len() as u64, out);
    out.extend_from_slice(bytes);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn encodings_match_the_protobuf_spec_examples() {
        let mut v = Vec::new();
        varint(300, &mut v);
        assert_eq!(v, [0xac, 0x02]);
        let mut f = Vec::new();
        int_field(1, 150, &mut f);
        assert_eq!(f, [0x08, 0x96, 0x01]);
        let mut s = Vec::new();
        bytes_field(2, b"testing", &mut s);
        assert_eq!(s, [0x12, 0x07, b't', b'e', b's', b't', b'i', b'n', b'g']);
    }
}
