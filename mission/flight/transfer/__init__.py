"""The MAVLink mission protocol, client side: upload, download, read-back comparison, link quality."""
