#!/bin/sh
# Stands in for a deployment check whose tool was not found when CMake ran: the test is reported as skipped.
echo "skipped: $1 is not installed"
exit 77
