ADMIN_TOKEN = "browser-test-experimenter-token-42"
