/*
 * gone_dep.c - TEST HELPER, not for users.
 *
 * libgone_dep.so exists only at link time: the test build links
 * libunresolved_dep.so against it, then leaves it out of the plugin folder,
 * so that loading libunresolved_dep.so fails with "cannot open shared
 * object file".
 */
int gone_dep_state_count(void);

int gone_dep_state_count(void)
{
    return 2;
}
